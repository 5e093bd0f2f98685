"""``stereonav eval`` on the bundled Middlebury pairs (tests/data/middlebury)."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from stereonav.tools.bench import evaluate

DATA = Path(__file__).resolve().parents[2] / "data" / "middlebury"
TSUKUBA = DATA / "tsukuba"


def tsukuba_args(*extra: str) -> list[str]:
    return [
        str(TSUKUBA / "scene1.row3.col3.ppm"), str(TSUKUBA / "scene1.row3.col4.ppm"),
        str(TSUKUBA / "truedisp.row3.col3.pgm"), "--scale", "16", "--max-disparity", "16",
        "--mask", str(TSUKUBA / "masks" / "nonocc.png"),
        "--mask-all", str(TSUKUBA / "masks" / "all.png"), *extra,
    ]


def run_json(capsys, *extra: str) -> dict:
    assert evaluate.main(tsukuba_args("--json", *extra)) == 0
    return json.loads(capsys.readouterr().out)


def test_stereonav_scores_on_tsukuba(capsys):
    r = run_json(capsys)
    assert r["method"] == "stereonav" and (r["width"], r["height"]) == (384, 288)
    nonocc, allp = r["nonocc"], r["all"]
    assert nonocc["bad"]["1"] <= 7.0
    assert nonocc["bad"]["2"] <= nonocc["bad"]["1"] <= allp["bad"]["1"]
    assert nonocc["density"] == 100.0
    assert 0 < nonocc["mae"] < 1.0
    # the masks: 'all' covers more pixels than 'nonocc', fewer than the image
    assert nonocc["pixels"] < allp["pixels"] < 384 * 288


def test_fast_method_scores_the_fast_path_within_its_bound_on_tsukuba(capsys):
    exact = run_json(capsys)
    fast = run_json(capsys, "--method", "fast")
    assert fast["method"] == "fast" and fast["nonocc"]["density"] == 100.0
    assert fast["nonocc"]["bad"]["1"] == pytest.approx(5.74, abs=0.01)  # docs/benchmarks.md
    assert fast["nonocc"]["bad"]["1"] <= exact["nonocc"]["bad"]["1"] + 0.3


@pytest.mark.parametrize("method", ["bm", "sgbm"])
def test_opencv_methods_count_invalid_pixels_as_bad(capsys, method):
    r = run_json(capsys, "--method", method)
    s = r["nonocc"]
    assert 50.0 < s["density"] < 100.0  # StereoBM/SGBM leave pixels without estimate
    assert s["bad"]["1"] >= 100.0 - s["density"]  # every invalid pixel is bad


def test_without_masks_every_known_pixel_counts_in_both_regions(capsys):
    args = tsukuba_args("--json")
    cut = args.index("--mask")
    assert evaluate.main(args[:cut] + args[cut + 4 :]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["nonocc"] == r["all"]
    gt = cv2.imread(str(TSUKUBA / "truedisp.row3.col3.pgm"), cv2.IMREAD_GRAYSCALE)
    assert r["all"]["pixels"] == int(np.count_nonzero(gt))


def test_text_output(capsys):
    assert evaluate.main(tsukuba_args()) == 0
    out = capsys.readouterr().out
    assert out.startswith("stereonav: D = 16, 384 x 288")
    rows = {line.split()[0]: line.split() for line in out.splitlines()[2:]}
    assert set(rows) == {"nonocc", "all"}
    assert float(rows["nonocc"][1].rstrip("%")) <= 7.0


@pytest.mark.parametrize(
    ("change", "words"),
    [
        (lambda a: [a[0], str(TSUKUBA / "missing.ppm"), *a[2:]], "does not exist"),
        (lambda a: [*a, "--max-disparity", "0"], "max_disparity"),
        (lambda a: [*a, "--scale", "-1"], "scale"),
        (lambda a: [*a, "--mask", str(DATA / "venus" / "masks" / "nonocc.png")], "mask"),
        (lambda a: [a[0], str(DATA / "venus" / "im6.ppm"), *a[2:]], "must match"),
        (lambda a: [a[0], a[1], str(DATA / "CITATION.md"), *a[3:]], "cannot read image"),
    ],
)
def test_bad_input_exits_2_with_one_line(capsys, change, words):
    assert evaluate.main(change(tsukuba_args())) == 2
    err = capsys.readouterr().err
    assert words in err and len(err.strip().splitlines()) == 1


TEDDY = DATA / "teddy"


@pytest.mark.parametrize(("argv", "says"), [
    # Tsukuba stored x16, scored without --scale: was "99.98% bad" and exit 0
    ([str(TSUKUBA / "scene1.row3.col3.ppm"), str(TSUKUBA / "scene1.row3.col4.ppm"),
      str(TSUKUBA / "truedisp.row3.col3.pgm")],
     "100.0% of the known ground truth is at or beyond --max-disparity 64 (99th percentile "
     "224 px at --scale 1): it looks stored scaled; pass --scale 16"),
    # inside the range but the wrong stored scale
    ([str(TSUKUBA / "scene1.row3.col3.ppm"), str(TSUKUBA / "scene1.row3.col4.ppm"),
      str(TSUKUBA / "truedisp.row3.col3.pgm"), "--scale", "4"],
     "the ground truth at --scale 4 agrees with the estimate at only 0% of the pixels: a "
     "wrong scale? pass --scale 16"),
    # the right scale, a range too small for the scene
    ([str(TEDDY / "im2.png"), str(TEDDY / "im6.png"), str(TEDDY / "disp2.pgm"), "--scale", "4",
      "--max-disparity", "32"],
     "43.6% of the known ground truth is at or beyond --max-disparity 32 (99th percentile "
     "48 px at --scale 4): the scene is nearer than the range; pass --max-disparity 64"),
])
def test_ground_truth_out_of_range_says_what_to_pass(capsys, argv, says):
    assert evaluate.main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"stereonav eval: {says}") and len(err.strip().splitlines()) == 1
    fixed = {"--scale 16": ["--scale", "16"], "--max-disparity 64": ["--max-disparity", "64"]}
    extra = next(v for k, v in fixed.items() if k in says)
    assert evaluate.main([*argv, *extra, "--json"]) == 0        # and what it says works
    assert json.loads(capsys.readouterr().out)["nonocc"]["bad"]["2"] < 25.0
