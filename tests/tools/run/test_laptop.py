"""``stereonav laptop``: decide (+ disparity) as children, stopped together."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
import zenoh

from stereonav.common.wire import keys
from stereonav.tools.run import laptop
from tests.support import default_sighup, free_port

ROOT = Path(__file__).resolve().parents[3]


def test_plan_builds_each_child_command(tmp_path: Path) -> None:
    args = laptop.build_parser().parse_args(
        ["--connect", "tcp/10.0.0.2:7447", "--with-disparity", "--robot", "r1",
         "--decide-args", "--stale-ms 300", "-v"])
    pipeline = laptop.plan(args)
    assert [s.name for s in pipeline.services] == ["decide", "disparity"]
    assert pipeline.router is None            # the robot's router: nothing started here
    decide, disparity = (pipeline.argv(s, pipeline.connect) for s in pipeline.services)
    assert decide == ["decide", "--robot", "r1", "--connect", "tcp/10.0.0.2:7447", "-v",
                      "--stale-ms", "300"]
    assert disparity == ["disparity", "--robot", "r1", "--connect", "tcp/10.0.0.2:7447",
                         "-v"]
    (tmp_path / "decide.json5").write_text("{}")
    args = laptop.build_parser().parse_args(["--certs", str(tmp_path)])
    pipeline = laptop.plan(args)
    assert pipeline.argv(pipeline.services[0], pipeline.connect)[-2:] == [
        "--config", str(tmp_path / "decide.json5")]


@pytest.mark.parametrize(("argv", "message"), [
    ([], "--connect tcp/ROBOT:7447"),
    (["--connect", "tcp/127.0.0.1:1", "--robot", "a/b"], "--robot"),
    (["--config", "/nonexistent.json5"], "no such file"),
    (["--certs", "/nonexistent", "--with-disparity"], "no decide.json5"),
    (["--connect", "tcp/127.0.0.1:1", "--decide-args", "'unclosed"], "--decide-args"),
])
def test_bad_options_exit_2(argv: list[str], message: str,
                            capsys: pytest.CaptureFixture[str]) -> None:
    assert laptop.main(argv) == 2
    assert message in capsys.readouterr().err


@pytest.fixture
def router() -> Iterator[tuple[int, zenoh.Session]]:
    port = free_port()
    conf = zenoh.Config.from_json5(json.dumps({
        "mode": "router", "listen": {"endpoints": [f"tcp/127.0.0.1:{port}"]},
        "scouting": {"multicast": {"enabled": False}, "delay": 0}}))
    with zenoh.open(conf) as session:
        yield port, session


def _alive(session: zenoh.Session) -> set[str]:
    return {keys.service_of(str(r.ok.key_expr))
            for r in session.liveliness().get(keys.alive_pattern(), timeout=1.0)
            if r.ok is not None}


def _wait(predicate, timeout: float) -> bool:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.1)
    return False


@contextmanager
def _laptop(port: int) -> Iterator[tuple[subprocess.Popen[str], dict[str, int]]]:
    """``stereonav laptop --with-disparity`` and its children's pids; whatever happens,
    the laptop process and every child are gone afterwards."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "stereonav.tools.cli", "laptop", "--connect",
         f"tcp/127.0.0.1:{port}",
         "--with-disparity"],
        cwd=ROOT, stdout=subprocess.PIPE, text=True, preexec_fn=default_sighup,
        env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.stdout is not None
    pids: dict[str, int] = {}
    try:
        deadline = time.monotonic() + 30
        while len(pids) < 2 and time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            match = re.match(r"started (\w+) pid=(\d+)", line)
            if match:
                pids[match[1]] = int(match[2])
        assert set(pids) == {"decide", "disparity"}, pids
        yield proc, pids
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for pid in pids.values():
            if not _gone(pid):
                os.kill(pid, signal.SIGKILL)


def _gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    # a zombie is gone for our purpose (its parent has not reaped it yet)
    with open(f"/proc/{pid}/stat") as fh:
        return fh.read().split(") ")[1].startswith("Z")


@pytest.mark.slow
def test_ctrl_c_stops_every_child(router: tuple[int, zenoh.Session]) -> None:
    port, session = router
    with _laptop(port) as (proc, pids):
        assert _wait(lambda: {"decide", "disparity"} <= _alive(session), 30)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(10) == 0
        assert all(_gone(pid) for pid in pids.values())
        assert _wait(lambda: not _alive(session), 5)


@pytest.mark.slow
def test_a_child_that_dies_stops_the_others(router: tuple[int, zenoh.Session]) -> None:
    port, session = router
    with _laptop(port) as (proc, pids):
        assert _wait(lambda: {"decide", "disparity"} <= _alive(session), 30)
        os.kill(pids["decide"], signal.SIGKILL)
        assert proc.wait(10) == 1
        assert _gone(pids["disparity"])


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"),
                    reason="the parent-death signal is Linux's prctl(PR_SET_PDEATHSIG)")
def test_killing_the_laptop_with_sigkill_stops_every_child(
        router: tuple[int, zenoh.Session]) -> None:
    port, session = router
    with _laptop(port) as (proc, pids):
        assert _wait(lambda: {"decide", "disparity"} <= _alive(session), 30)
        proc.kill()                       # no handler runs: only the kernel can tell them
        proc.wait(5)
        assert _wait(lambda: all(_gone(pid) for pid in pids.values()), 10), pids
        assert _wait(lambda: not _alive(session), 5)


@pytest.mark.slow
def test_sighup_a_closed_terminal_stops_every_child_cleanly(
        router: tuple[int, zenoh.Session]) -> None:
    port, session = router
    with _laptop(port) as (proc, pids):
        assert _wait(lambda: {"decide", "disparity"} <= _alive(session), 30)
        proc.send_signal(signal.SIGHUP)
        assert proc.wait(10) == 0          # stopped as on Ctrl-C, not killed by SIGHUP
        assert all(_gone(pid) for pid in pids.values())
        assert _wait(lambda: not _alive(session), 5)
