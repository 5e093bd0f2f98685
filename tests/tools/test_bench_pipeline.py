"""``stereonav bench --pipeline``: a short smoke run and its JSON fields."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from stereonav.tools import bench_pipeline


def test_memory_of_this_process():
    mem = bench_pipeline.memory_kb(os.getpid())
    assert mem["vmhwm_kb"] >= mem["vmrss_kb"] > 1000


@pytest.mark.parametrize("argv, words", [
    (["--sizes", "big"], "WIDTHxHEIGHT"),
    (["--seconds", "0"], "--seconds must be > 0"),
    (["--sizes", "80x60"], "too small"),
])
def test_bad_flags_are_exit_2(argv, words, capsys):
    assert bench_pipeline.main(argv) == 2
    assert words in capsys.readouterr().err


@pytest.mark.slow
def test_smoke_run_prints_json_with_every_field():
    out = subprocess.run([sys.executable, "-m", "stereonav.tools.cli", "bench", "--pipeline",
                          "--seconds", "0.5", "--sizes", "160x120", "--json"],
                         capture_output=True, text=True, timeout=180)
    assert out.returncode == 0, out.stdout + out.stderr
    result = json.loads(out.stdout)
    (run,) = result["runs"]
    assert run["size"] == "160x120" and run["sustainable_hz"] > 0
    for phase in ("nominal", "overload"):
        m = run[phase]
        assert m["sent"] > 0 and 0 < m["decided"] <= m["sent"]
        assert set(m["dropped"]) == {"disparity", "decide"}
        for name in ("latency_ms", "compute_ms", "overhead_ms", "wait_ms"):
            assert {"p50", "p99", "max"} <= set(m[name])
        assert m["latency_ms"]["p50"] > m["compute_ms"]["p50"] > 0
    assert run["nominal"]["rate_hz"] == 30.0
    assert isinstance(run["overload"]["p99_under_3x_compute"], bool)
    for name in ("router", "disparity", "decide"):
        assert result["memory"][name]["vmrss_kb"] > 10_000
