"""``stereonav demo``: the main job in one command."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from stereonav.common.wire import messages
from stereonav.tools.run import demo
from tests.support import default_sighup, free_port


def test_summary_counts_agreement_and_latency():
    expected = ["forward", "left", "right"]
    tally = demo.Tally(expected)
    for seq, action in enumerate(["forward", "left", "left"]):
        tally.add(messages.Direction("demo", seq, 1, 0.0, 0.5, action, 0, 0, 0, 10.0 + seq))
    tally.add(messages.Direction("demo", 0, 1, 0.0, 0.0, "stop", 0, 0, 0, 1.0, stale=True,
                                 reason="x"))
    lines, ok = demo.summary(tally, sent=3)
    assert not ok
    assert lines[0] == ("frames sent 3, decided 3 of 3; actions agree with the sample's "
                        "expected actions: 2/3")
    assert lines[1] == "latency capture -> decision (ms): p50 11.0  p99 12.0  max 12.0"
    assert tally.stale == 1


def test_bad_flags_are_exit_2(capsys):
    assert demo.main(["--fps", "0"]) == 2
    assert demo.main(["--port", "70000"]) == 2
    assert "--port must be 0..65535" in capsys.readouterr().err


def test_a_port_in_use_is_exit_2_before_anything_starts(capsys):
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        assert not demo.port_is_free(port)
        assert demo.main(["--port", str(port)]) == 2
    assert f"port {port} on 127.0.0.1 is in use" in capsys.readouterr().err
    assert demo.port_is_free(port)


@pytest.mark.slow
def test_demo_runs_from_another_folder_and_every_decision_agrees(tmp_path):
    out = subprocess.run([sys.executable, "-m", "stereonav.tools.cli", "demo"], capture_output=True,
                         text=True, timeout=120, cwd=tmp_path)
    assert out.returncode == 0, out.stdout + out.stderr
    lines = out.stdout.splitlines()
    decisions = [ln for ln in lines if ln.split()[:1] and ln.split()[0].isdigit()]
    assert all(ln.endswith(" ok") for ln in decisions)
    assert len(decisions) == 60
    assert "frames sent 60, decided 60 of 60; actions agree with the sample's expected " \
           "actions: 60/60" in lines
    assert any(ln.startswith("latency capture -> decision (ms): p50 ") for ln in lines)
    assert lines[-1] == "demo ok"


def _children_of(pid: int) -> set[int]:
    found = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(") ", 1)[1].split()
        except (OSError, IndexError):
            continue
        if int(fields[1]) == pid:
            found.add(int(stat.parent.name))
    return found


def _gone(pid: int) -> bool:
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return True
    return text.rsplit(") ", 1)[1].startswith("Z")     # a zombie is gone for our purpose


def _wait(predicate, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)
    return True


def _start_demo(tmp_path: Path) -> tuple[subprocess.Popen[str], int, set[int]]:
    """The demo on a free port, once its router listens and its three first children run."""
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "stereonav.tools.cli", "demo", "--port",
                             str(port), "--log-dir", str(tmp_path / "logs")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=default_sighup)
    ok = _wait(lambda: not demo.port_is_free(port) and len(_children_of(proc.pid)) >= 3, 60)
    children = _children_of(proc.pid)
    if not ok:
        proc.kill()
        raise AssertionError(f"demo did not start its children: {proc.communicate()}")
    return proc, port, children


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"),
                    reason="the parent-death signal is Linux's prctl(PR_SET_PDEATHSIG)")
def test_a_killed_demo_leaves_no_child_and_frees_its_port(tmp_path):
    proc, port, children = _start_demo(tmp_path)
    try:
        proc.kill()
        proc.wait(5)
        assert _wait(lambda: all(_gone(pid) for pid in children), 10), children
        assert _wait(lambda: demo.port_is_free(port), 5)
    finally:
        for pid in children:
            if not _gone(pid):
                os.kill(pid, signal.SIGKILL)


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGHUP], ids=["SIGINT", "SIGHUP"])
def test_ctrl_c_or_sighup_stops_the_demo_with_the_summary_so_far(tmp_path, sig):
    proc, port, children = _start_demo(tmp_path)
    try:
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=30)
        assert proc.returncode == 130, err
        assert "stereonav demo: interrupted; so far decided " in out, out
        assert "actions agree with the sample's expected actions: " in out
        assert all(_gone(pid) for pid in children)
        assert demo.port_is_free(port)
    finally:
        if proc.poll() is None:
            proc.kill()
        for pid in children:
            if not _gone(pid):
                os.kill(pid, signal.SIGKILL)
