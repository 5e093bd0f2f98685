"""Process setup without Zenoh (common/runtime/process.py): logging, signals, sizes."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from stereonav.common.errors import UsageError
from stereonav.common.runtime import process
from stereonav.common.runtime.process import parse_size

ROOT = Path(__file__).resolve().parents[3]

#: commands that never open a session, each with arguments that get past its logging setup
#: and stop at once with a usage error (exit 2)
NO_ZENOH = {
    "disparity-image": ["/no/left.png", "/no/right.png"],
    "eval": ["/no/left.png", "/no/right.png", "/no/gt.pfm"],
    "synth": ["/no/such/folder", "--frames", "0"],
    "bench": ["--runs", "0"],
    "plot": ["/no/run.mcap", "-o", "/no/such/plot.gif"],
    "eval-run": ["/no/run.mcap"],
    "certs": ["/no/such/certs", "--days", "0"],
    "bandwidth": ["--frames", "0"],
}

_PROBE = """
import json, logging, sys
from stereonav.tools import cli
from stereonav.common.runtime.process import install_stop_handlers, run_until_signal, setup_logging

code = cli.main(json.loads(sys.argv[1]))
print(json.dumps([code, "zenoh" in sys.modules, bool(logging.getLogger().handlers)]))
"""


def _probe(*argv: str) -> list:
    """[exit code, Zenoh imported?, logging set up?] of ``stereonav ARGV`` in a fresh
    interpreter."""
    out = subprocess.run([sys.executable, "-c", _PROBE, json.dumps(argv)], cwd=ROOT,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("name", sorted(NO_ZENOH))
def test_commands_without_zenoh_do_not_import_it(name: str) -> None:
    assert _probe(name, *NO_ZENOH[name]) == [2, False, True]


def test_a_zenoh_command_loads_zenoh_and_its_log() -> None:
    assert _probe("echo", "--robot", "a/b") == [2, True, True]


def test_stop_handlers_set_the_event_on_sigterm() -> None:
    old = signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)
    try:
        stop = process.install_stop_handlers()
        os.kill(os.getpid(), signal.SIGTERM)
        assert stop.wait(1)
    finally:
        signal.signal(signal.SIGTERM, old[0])
        signal.signal(signal.SIGINT, old[1])


@pytest.mark.skipif(not hasattr(signal, "SIGHUP"), reason="no SIGHUP here")
def test_sighup_stops_a_parent_of_children_unless_nohup_ignores_it() -> None:
    saved = {sig: signal.getsignal(sig) for sig in process.STOP_SIGNALS_WITH_HUP}
    try:
        signal.signal(signal.SIGHUP, signal.SIG_DFL)
        stop = process.install_stop_handlers(signals=process.STOP_SIGNALS_WITH_HUP)
        os.kill(os.getpid(), signal.SIGHUP)
        assert stop.wait(1)
        signal.signal(signal.SIGHUP, signal.SIG_IGN)              # as under nohup
        process.install_stop_handlers(signals=process.STOP_SIGNALS_WITH_HUP)
        assert signal.getsignal(signal.SIGHUP) == signal.SIG_IGN
    finally:
        for sig, handler in saved.items():
            signal.signal(sig, handler)


def test_run_until_signal_ticks_until_stopped() -> None:
    stop = threading.Event()
    ticks: list[int] = []

    def tick() -> None:
        ticks.append(1)
        if len(ticks) == 3:
            stop.set()

    process.run_until_signal(stop, tick, period=0.01)
    assert len(ticks) == 3


def test_parse_size():
    assert parse_size("640x480") == (640, 480)
    assert parse_size("64X48") == (64, 48)
    for bad in ("640", "ax4", "0x5", "1x2x3"):
        with pytest.raises(UsageError):
            parse_size(bad)


def test_bound_heap_maps_big_buffers_on_their_own_on_glibc():
    import platform

    from stereonav.common.runtime.process import bound_heap, trim_heap

    if platform.libc_ver()[0] != "glibc":
        pytest.skip("mallopt/malloc_trim are glibc's")
    assert bound_heap() is True
    trim_heap()
