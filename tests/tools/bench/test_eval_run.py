"""``stereonav eval-run``: decisions scored against the bundled sample's expected actions."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from stereonav.common.datasets import scenes
from stereonav.common.media.recording import Recorder
from stereonav.common.wire import messages
from stereonav.tools.bench import eval_run

EXPECTED = scenes.expected_actions()
N = len(EXPECTED)
WRONG = {"forward": "left", "left": "right", "right": "backward", "backward": "forward"}


def _direction(seq: int, action: str, stale: bool = False) -> messages.Direction:
    return messages.Direction(robot="bot", seq=seq, stamp_ns=1_000 + seq, angle_deg=0.0,
                              backward=0.5, action=action, left_pct=0.0, center_pct=0.0,
                              right_pct=0.0, latency_ms=5.0, stale=stale,
                              reason="no disparity" if stale else "")


def write_run(path: Path, seqs: list[int], wrong: set[int], stale: set[int]) -> None:
    with Recorder(path, foxglove=False) as rec:
        for seq in seqs:
            want = EXPECTED[seq % N]
            if seq in stale:
                d = _direction(seq, "stop", stale=True)
            else:
                d = _direction(seq, WRONG[want] if seq in wrong else want)
            rec.write_message(d, log_time_ns=10_000 + seq)


def test_scores_and_confusion_over_two_loops(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    run = tmp_path / "run.mcap"
    seqs = [s for s in range(2 * N) if s != 5]          # frame 5 decided once only
    wrong = {0, N + 1, 2 * N - 1}
    stale = {10}
    write_run(run, seqs, wrong, stale)
    assert eval_run.main([str(run), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["decisions"] == 2 * N - 2                 # the stale stop is not scored
    assert out["correct"] == 2 * N - 2 - 3
    assert out["accuracy"] == pytest.approx((2 * N - 5) / (2 * N - 2), abs=1e-6)
    assert out["stale"] == 1 and out["frames_missing"] == []
    assert out["frames_decided"] == N
    assert sum(row["stop"] for row in out["confusion"].values()) == 0
    assert eval_run.main([str(run), "--json", "--include-stale"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["decisions"] == 2 * N - 1 and out["correct"] == 2 * N - 1 - 4
    conf = out["confusion"]
    e0, e1, elast = EXPECTED[0], EXPECTED[1], EXPECTED[N - 1]
    assert conf[e0][WRONG[e0]] >= 1 and conf[e1][WRONG[e1]] >= 1
    assert conf[elast][WRONG[elast]] >= 1
    assert conf[EXPECTED[10]]["stop"] == 1
    assert sum(sum(row.values()) for row in conf.values()) == 2 * N - 1
    for action in ("forward", "left", "right", "backward"):
        assert sum(conf[action].values()) == 2 * EXPECTED.count(action) - (
            1 if EXPECTED[5] == action else 0)


def test_table_output_and_missing_frames(tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    run = tmp_path / "run.mcap"
    write_run(run, list(range(0, N, 2)), set(), set())
    assert eval_run.main([str(run)]) == 0
    text = capsys.readouterr().out
    assert f"{N // 2}/{N // 2} decisions right (100.0 %)" in text
    header = next(line for line in text.splitlines() if line.startswith("expected"))
    assert header.split()[3:] == ["forward", "left", "right", "backward", "stop", "total"]
    assert "sample frames never decided: 1, 3, 5" in text


def test_min_accuracy_and_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = tmp_path / "run.mcap"
    write_run(run, list(range(N)), set(range(N // 2)), set())
    assert eval_run.main([str(run), "--min-accuracy", "0.9"]) == 1
    assert "below 0.9" in capsys.readouterr().err
    assert eval_run.main([str(run), "--min-accuracy", "0.4"]) == 0
    assert eval_run.main([str(run), "--min-accuracy", "2"]) == 2
    assert eval_run.main([str(tmp_path / "nope.mcap")]) == 2
    assert eval_run.main([str(run), "--manifest", str(tmp_path)]) == 2
    assert "no manifest" in capsys.readouterr().err
    assert eval_run.main([str(run), "--robot", "other"]) == 2
    assert "has no recorded directions of robot 'other' (it has: " in capsys.readouterr().err
