"""``stereonav up PIPELINE.toml``: dry run, bad files, and a real pipeline whose children
die with the launcher, SIGKILL included."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from stereonav.tools.run import up

ROOT = Path(__file__).resolve().parents[3]


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "stereonav.tools.cli", "up", *args],
                          capture_output=True, text=True, timeout=60, cwd=ROOT)


def test_dry_run_prints_each_command_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert up.main([str(ROOT / "deploy/pipelines/laptop.toml"), "--dry-run",
                    "--connect", "tcp/10.0.0.5:7447", "--robot", "rover"]) == 0
    out = capsys.readouterr().out.splitlines()
    config = ROOT / "deploy" / "zenoh" / "laptop.json5"
    assert out == [f"decide: stereonav decide --robot rover --connect tcp/10.0.0.5:7447 "
                   f"--config {config}"]


@pytest.mark.parametrize(("text", "words"), [
    ("[services.bogus]\n", "services.bogus.command: 'bogus' is not a stereonav command"),
    ("[services.a]\ncommand = 'up'\n", "services.a.command: 'up' is not"),
    ("[services.camera]\nflags = { fps = [] , x = {} }\n", "services.camera.flags.x"),
])
def test_a_bad_pipeline_is_exit_2_with_one_line(tmp_path: Path, text: str, words: str) -> None:
    path = tmp_path / "p.toml"
    path.write_text(text)
    out = _run(str(path))
    assert out.returncode == 2, out.stderr
    assert words in out.stderr and "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1, out.stderr


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:                                # a zombie (not yet reaped) counts as gone
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split()[2] != "Z"
    except OSError:
        return False


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="parent-death signal: Linux")
def test_a_pipeline_comes_up_streams_and_dies_with_a_killed_launcher(tmp_path: Path) -> None:
    path = tmp_path / "p.toml"
    path.write_text('[pipeline]\nrobot = "uptest"\n[router]\nlisten = ["tcp/127.0.0.1:0"]\n'
                    '[services.decide]\n[services.echo]\nafter = ["decide"]\n'
                    'flags = { no-stale = true }\n')
    proc = subprocess.Popen([sys.executable, "-m", "stereonav.tools.cli", "up", str(path)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            cwd=ROOT, start_new_session=True)
    lines: list[str] = []
    try:
        assert proc.stdout is not None
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            lines.append(line)
            if "is up after" in line:
                break
        text = "".join(lines)
        assert "is up after" in text, text
        assert re.search(r"^decide +\| .*decide ready", text, re.M), text
        assert re.search(r"^router +\| listening on tcp/127\.0\.0\.1:\d+", text, re.M), text
        pids = {m.group(1): int(m.group(2))
                for m in re.finditer(r"started (\w+) pid=(\d+)", text)}
        assert set(pids) == {"router", "decide", "echo"}, text
        assert all(_alive(p) for p in pids.values())
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
        deadline = time.monotonic() + 15
        while any(_alive(p) for p in pids.values()) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not [n for n, p in pids.items() if _alive(p)], "children outlived the launcher"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
