"""``stereonav demo``: the main job in one command."""

from __future__ import annotations

import socket
import subprocess
import sys

import pytest

from stereonav.common.wire import messages
from stereonav.tools import demo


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
