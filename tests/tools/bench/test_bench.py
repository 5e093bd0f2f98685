"""``stereonav bench``: smoke test with tiny sizes, the table, bad input, --pipeline dispatch."""

from __future__ import annotations

import json
import sys
import types

import numpy as np
import pytest

from stereonav.tools.bench import bench

TINY = ["--sizes", "96x40", "112x32", "--disparities", "16", "32", "--runs", "1"]


def test_json_report_structure_and_positive_ratios(capsys):
    assert bench.main([*TINY, "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["runs"] == 1 and report["bm_block"] == 19 and report["sgbm_block"] == 5
    rows = report["results"]
    assert len(rows) == 2 * 2 * 4  # sizes x disparities x methods
    seen = {(r["width"], r["height"], r["max_disparity"], r["method"]) for r in rows}
    assert (96, 40, 32, "stereonav") in seen and (112, 32, 16, "sgbm") in seen
    for r in rows:
        assert r["ms"] > 0 and r["fps"] == pytest.approx(1e3 / r["ms"])
        assert isinstance(r["ratio_to_bm"], float) and r["ratio_to_bm"] > 0
        assert r["min_ratio_to_bm"] > 0 and 0 < r["min_ms"] <= r["ms"]
        assert len(r["samples_ms"]) == 1
        if r["method"] == "bm":
            assert r["ratio_to_bm"] == pytest.approx(1.0)
    assert report["first_warm_up_s"] >= 0
    assert len(report["configurations"]) == 4


def test_json_is_one_line_with_the_roofline_of_the_last_configuration(capsys):
    assert bench.main(["--sizes", "96x40", "--disparities", "16", "32", "--runs", "2",
                       "--json"]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    last = json.loads(out[-1])
    assert last["width"] == 96 and last["height"] == 40 and last["max_disparity"] == 32
    for name in ("stereo_ms", "fast_ms", "stereobm_ms", "sgbm_ms", "peak_gflops", "stereo_gflops",
                 "roofline_share", "roofline_share_cpu"):
        assert last[name] > 0, name
    work = 96 * 40 * 32 * 38
    assert last["stereo_gflops"] == pytest.approx(2 * work / last["stereo_ms"] / 1e6)
    assert last["roofline_share"] == pytest.approx(last["stereo_gflops"] / last["peak_gflops"])
    assert [c["max_disparity"] for c in last["configurations"]] == [16, 32]


def test_text_table(capsys):
    assert bench.main(["--sizes", "96x40", "--disparities", "16", "--runs", "2"]) == 0
    out = capsys.readouterr().out
    assert "median of 2 rounds" in out and "StereoSGBM block 5" in out
    lines = [line for line in out.splitlines() if line.strip().startswith("96x40")]
    assert [line.split()[2] for line in lines[:4]] == ["stereonav", "fast", "bm", "sgbm"]
    assert all(float(line.split()[3]) > 0 for line in lines[:4])
    (roof,) = lines[4:]  # the exact path against the machine's peak
    peak, gflops, share, peak_cpu, gflops_cpu, share_cpu = map(float, roof.split()[2:])
    assert peak > 0 and gflops > 0 and share == pytest.approx(gflops / peak, abs=0.01)
    assert share_cpu == pytest.approx(gflops_cpu / peak_cpu, abs=0.01)
    assert "W x H x D x 38 multiply-adds" in out


def test_methods_subset_without_bm_has_no_ratio(capsys):
    assert bench.main(["--sizes", "96x40", "--disparities", "16", "--runs", "1",
                       "--methods", "stereonav", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)["results"]
    assert [r["method"] for r in rows] == ["stereonav"] and rows[0]["ratio_to_bm"] is None


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["--runs", "0"], "--runs"),
        (["--disparities", "20"], "multiple of 16"),
        (["--sizes", "40x40", "--disparities", "32"], "too narrow"),
        (["--sizes", "96x10", "--disparities", "16"], "lower than"),
    ],
)
def test_bad_input_exits_2_with_one_line(argv, words, capsys):
    assert bench.main(argv) == 2
    err = capsys.readouterr().err
    assert words in err and len(err.strip().splitlines()) == 1


def test_bad_size_syntax_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as info:
        bench.main(["--sizes", "640by480"])
    assert info.value.code == 2
    assert "640x480" in capsys.readouterr().err


def test_pipeline_flag_dispatches_to_bench_pipeline(monkeypatch):
    calls: list[list[str]] = []
    fake = types.ModuleType("stereonav.tools.bench.bench_pipeline")
    fake.main = lambda argv=None: calls.append(list(argv)) or 7  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "stereonav.tools.bench.bench_pipeline", fake)
    from stereonav.tools import bench as group

    monkeypatch.setattr(group, "bench_pipeline", fake, raising=False)
    assert bench.main(["--pipeline", "--seconds", "3"]) == 7
    assert calls == [["--seconds", "3"]]


def test_textured_pair_is_a_shifted_texture():
    left, right = bench.textured_pair(200, 80, 64)
    assert left.shape == right.shape == (80, 200) and left.dtype == np.uint8
    assert left.std() > 20  # textured
    d = round(0.15 * 64)  # background: left x matches right x - d
    diff = np.abs(left[:10, 100:190].astype(int) - right[:10, 100 - d : 190 - d].astype(int))
    assert diff.mean() < 6


def test_sizes_and_disparities_by_commas_as_for_the_pipeline(capsys):
    assert bench.main(["--sizes", "96x40,112x32", "--disparities", "16,32", "--runs", "1",
                       "--methods", "stereonav", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)["results"]
    assert {(r["width"], r["height"], r["max_disparity"]) for r in rows} == {
        (96, 40, 16), (96, 40, 32), (112, 32, 16), (112, 32, 32)}


def test_decisions_table_gives_cpu_and_agreement_per_scale(capsys):
    assert bench.main(["--decisions", "--sizes", "160x120", "--disparities", "32",
                       "--scales", "1,0.5", "--precisions", "exact", "--json"]) == 0
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    full, half = report["rows"]
    assert (full["scale"], half["scale"]) == (1.0, 0.5)
    assert full["agreement"] is None and full["frames"] == report["sample_frames"] == 60
    assert 0 <= half["same_action"] <= 60
    assert half["agreement"] == pytest.approx(half["same_action"] / 60)
    assert half["agreement"] > 0.5  # a coarser map of the same scenes mostly agrees
    assert full["cpu_ms"] > half["cpu_ms"] > 0


def test_decisions_compare_the_fast_precision_with_the_exact_path(capsys):
    assert bench.main(["--decisions", "--sizes", "160x120", "--disparities", "32",
                       "--scales", "1", "--json"]) == 0
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    exact, fast = report["rows"]
    assert (exact["precision"], fast["precision"]) == ("exact", "fast")
    assert exact["agreement"] is None
    assert fast["agreement"] == pytest.approx(fast["same_action"] / 60)
    assert fast["agreement"] >= 0.9  # the same scenes, another aggregation
    assert fast["cpu_ms"] < exact["cpu_ms"]


def test_decisions_refuse_a_precision_plainly(capsys):
    with pytest.raises(SystemExit) as info:
        bench.main(["--decisions", "--precisions", "exact,quick"])
    assert info.value.code == 2
    assert "'quick' is not a precision; choose from exact, fast" in capsys.readouterr().err


def test_decisions_refuse_a_scale_the_service_does_not_take(capsys):
    assert bench.main(["--decisions", "--scales", "0.3"]) == 2
    assert "0.3 is not one of 1, 0.5, 0.25" in capsys.readouterr().err


def test_stages_report_every_stage_of_the_exact_path(capsys):
    assert bench.main(["--stages", "--sizes", "96x40", "--disparities", "16,32", "--runs", "1",
                       "--json"]) == 0
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert report["runs"] == 1 and [r["max_disparity"] for r in report["rows"]] == [16, 32]
    row = report["rows"][0]
    assert list(row["stages"]) == ["enhance", "rows", "costs", "vertical", "horizontal",
                                   "output", "other"]
    assert set(row["cached"]) == {"costs", "vertical", "horizontal", "aggregation"}
    assert row["roofline_share_cpu"] == pytest.approx(38 / row["frame_slots"])
    assert row["frame_cpu_ms"] > 0 and row["ceiling_share"] > 0
    assert bench.main(["--stages", "--sizes", "96x40", "--disparities", "16", "--runs",
                       "1"]) == 0
    out = capsys.readouterr().out
    assert "96x40, D = 16: frame" in out and "vertical + horizontal alone, cached" in out


def test_stages_without_the_enhancement_give_it_no_time(capsys):
    assert bench.main(["--stages", "--no-enhance", "--sizes", "96x40", "--disparities", "16",
                       "--runs", "1", "--json"]) == 0
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert report["enhance"] is False
    assert report["rows"][0]["stages"]["enhance"]["cpu_ms"] == 0.0
