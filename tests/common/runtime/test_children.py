"""Child processes (common/runtime/children.py): the parent-death signal."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from stereonav.common.runtime.children import Child, parent_death_hook

PARENT = """
import sys, time
from stereonav.common.runtime.children import Child
child = Child("sleeper", argv=[sys.executable, "-c", "import time; time.sleep(60)"],
              die_with_parent={die})
print(child.pid, flush=True)
time.sleep(60)
"""


def _running(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(") ", 1)[1][0]
    except OSError:
        return False
    return state != "Z"


def _orphan_after_sigkill(die: bool) -> tuple[int, bool]:
    """A parent starts a sleeping child and is SIGKILLed: (child pid, still running a
    while later: up to 5 s for it to go when it should, 1 s to see it stay)."""
    parent = subprocess.Popen([sys.executable, "-c", PARENT.format(die=die)],
                              stdout=subprocess.PIPE, text=True)
    assert parent.stdout is not None
    pid = int(parent.stdout.readline())
    parent.kill()
    parent.wait(5)
    deadline = time.monotonic() + (5 if die else 1)
    while _running(pid) and time.monotonic() < deadline:
        time.sleep(0.02)
    return pid, _running(pid)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="prctl is Linux's")
def test_a_child_dies_with_its_parent_only_when_asked() -> None:
    pid, running = _orphan_after_sigkill(True)
    assert not running
    pid, running = _orphan_after_sigkill(False)
    try:
        assert running            # the default: an orphan lives on (what laptop/demo had)
    finally:
        os.kill(pid, signal.SIGKILL)


def test_no_hook_where_there_is_no_prctl(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sys, "platform", "darwin")
    assert parent_death_hook() is None


def test_echo_prefixes_each_line_and_keeps_the_tail(tmp_path: Path) -> None:
    import io

    buf = io.StringIO()
    child = Child("talker", argv=[sys.executable, "-c", "print('one'); print('two')"],
                  echo=buf, prefix="talker | ")
    assert child.wait(30) == 0
    child.stop()
    assert buf.getvalue() == "talker | one\ntalker | two\n"
    assert child.text() == "one\ntwo\n"
    logged = Child("logged", argv=[sys.executable, "-c", "print('x')"], echo=io.StringIO(),
                   log_path=tmp_path / "l.log")
    logged.wait(30)
    logged.stop()
    assert (tmp_path / "l.log").read_text() == "x\n"
