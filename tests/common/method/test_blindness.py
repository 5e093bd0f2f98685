"""A blind view (common/method/blindness.py) is told from a real one: the defaults fire on
black, uniform, saturated, pure-noise and lens-cap frames, and never on the bundled sample,
the Middlebury pairs or frames of simulator runs (including a robot about to touch a box,
where the left-right check fails because the box is nearer than the largest disparity)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from stereonav.common.datasets import scenes
from stereonav.common.method import blindness as B
from stereonav.common.method.traversability import DEFAULT_BORDER, windows
from stereonav.common.sim.render import StereoFrame
from stereonav.common.wire.messages import Direction

DATA = Path(__file__).resolve().parents[2] / "data" / "middlebury"
MIDDLEBURY = {"teddy": ("im2.png", "im6.png"),
              "tsukuba": ("scene1.row3.col3.ppm", "scene1.row3.col4.ppm"),
              "venus": ("im2.ppm", "im6.ppm")}
H, W = 240, 320


def reason(left: np.ndarray, right: np.ndarray) -> str | None:
    return B.blind_reason(B.view_quality(left, right))


def _noise(rng: np.random.Generator, mean: float, std: float) -> np.ndarray:
    return np.clip(mean + rng.normal(0.0, std, (H, W)), 0, 255).astype(np.uint8)


def _blind_frames() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(3)
    frames = {
        "black": (np.zeros((H, W), np.uint8),) * 2,
        "uniform gray": (np.full((H, W), 128, np.uint8),) * 2,
        "saturated": (np.full((H, W), 255, np.uint8),) * 2,
        "pure noise": (rng.integers(0, 256, (H, W), dtype=np.uint8),
                       rng.integers(0, 256, (H, W), dtype=np.uint8)),
        "colour black": (np.zeros((H, W, 3), np.uint8),) * 2,
    }
    for std in (1.0, 2.0, 4.0, 8.0, 30.0):   # lens cap: dark, the sensor's noise only
        frames[f"lens cap, noise {std:g}"] = (_noise(rng, 12, std), _noise(rng, 12, std))
    return frames


@pytest.mark.parametrize("name", list(_blind_frames()))
def test_the_defaults_fire_on_views_that_cannot_be_seen(name: str) -> None:
    left, right = _blind_frames()[name]
    why = reason(left, right)
    assert why is not None and why.startswith("blind: "), (name, B.view_quality(left, right))


def test_the_defaults_never_fire_on_the_bundled_sample() -> None:
    folder = scenes.sample_dir()
    qualities = []
    for lp, rp in zip(sorted((folder / "left").glob("*.png")),
                      sorted((folder / "right").glob("*.png")), strict=True):
        q = B.view_quality(cv2.imread(str(lp), 0), cv2.imread(str(rp), 0))
        assert B.blind_reason(q) is None, (lp.name, q)
        qualities.append(q)
    assert len(qualities) == 60
    # the margins the defaults keep (docs/reliability.md)
    assert min(q.textured_pct for q in qualities) > 80.0
    assert min(q.correlation for q in qualities) > 0.8
    assert min(q.confident_pct for q in qualities) > 60.0


@pytest.mark.parametrize("name", list(MIDDLEBURY))
def test_the_defaults_never_fire_on_the_middlebury_pairs(name: str) -> None:
    a, b = MIDDLEBURY[name]
    left, right = cv2.imread(str(DATA / name / a)), cv2.imread(str(DATA / name / b))
    q = B.view_quality(left, right)
    assert B.blind_reason(q) is None and q.textured_pct > 30 and q.correlation > 0.9, q


@pytest.mark.slow  # a whole simulator run: ~30 s here
def test_the_defaults_never_fire_on_a_simulator_run_up_to_its_collision() -> None:
    """World 0 of sim-bench, the paper's rules: the robot drives into a box; on its last
    frames the box is nearer than 64 px of disparity allow and a window fails the
    left-right check on 70 % of its pixels, yet the view is not blind."""
    from stereonav.common.sim import run as sim
    from stereonav.common.sim.world import random_world

    world = random_world(0)
    decide = sim.local_decider(world=world)
    seen: list[B.ViewQuality] = []
    worst_window: list[float] = []

    def judged(seq: int, frame: StereoFrame, stamp_ns: int) -> Direction:
        seen.append(B.view_quality(frame.left, frame.right))
        worst_window.append(min(B.confident_pct(frame.left, frame.right)))
        return decide(seq, frame, stamp_ns)

    result = sim.run(world, sim.InProcessLink(judged), sim.SimParams(duration_s=12))
    assert result.summary.collided and len(seen) > 50
    assert [q for q in seen if B.blind_reason(q) is not None] == []
    assert min(worst_window) < 40.0          # the hard case happened


def test_the_full_resolution_mask_is_used_when_given() -> None:
    mask = np.zeros((H, W), bool)
    mask[:, : W // 2] = True
    shares = B.confident_pct(np.zeros((H, W), np.uint8), np.zeros((H, W), np.uint8),
                             unknown=mask)
    assert shares[0] == 0.0 and shares[2] == 100.0


def test_a_threshold_of_zero_switches_a_check_off() -> None:
    q = B.ViewQuality(textured_pct=0.0, confident_pct=100.0, correlation=1.0)
    assert B.blind_reason(q) is not None and B.blind_reason(q, 0.0) is None
    with pytest.raises(ValueError, match=r"--blind-texture-pct must be in 0\.\.100"):
        B.check_thresholds(120.0, 15.0)


def _float_textured(gray: np.ndarray) -> list[float]:
    """textured_pct's definition, in float64 (the implementation works in 8-bit integers)."""
    gx = cv2.Sobel(gray, cv2.CV_64F, 1, 0, ksize=3)
    gy = cv2.Sobel(gray, cv2.CV_64F, 0, 1, ksize=3)
    mask = gx * gx + gy * gy >= B.TEXTURE_GRADIENT ** 2
    return [float(mask[y0:y1, x0:x1].mean()) * 100.0
            for x0, y0, x1, y1 in windows(gray.shape[1], gray.shape[0], DEFAULT_BORDER)]


def _float_correlation(gray: np.ndarray) -> list[float]:
    """correlation's definition, in float64 (the implementation works from variances)."""
    out = []
    for x0, y0, x1, y1 in windows(gray.shape[1], gray.shape[0], DEFAULT_BORDER):
        part = gray[y0:y1, x0:x1].astype(np.float64)
        a, b = part[:, :-1] - part[:, :-1].mean(), part[:, 1:] - part[:, 1:].mean()
        denom = np.sqrt((a * a).mean() * (b * b).mean())
        out.append(1.0 if denom < 1e-6 else float((a * b).mean() / denom))
    return out


def _measured_images() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(7)
    x = np.arange(W, dtype=np.int32)[None, :].repeat(H, 0)
    images = {name: pair[0] if pair[0].ndim == 2 else cv2.cvtColor(pair[0], cv2.COLOR_BGR2GRAY)
              for name, pair in _blind_frames().items()}
    images["sample 30"] = scenes.sample_pairs((W, H))[30][0]
    images["teddy"] = cv2.resize(cv2.imread(str(DATA / "teddy" / "im2.png"), 0), (W, H))
    # ramps whose Sobel gradient is 14, 16 and 18: just under, at and over the threshold
    for slope in (1.75, 2.0, 2.25):
        images[f"ramp {slope}"] = np.clip(x * slope, 0, 255).astype(np.uint8)
    # |gx| and |gy| around 16 together (10 + 13: under, 12 + 12: over the magnitude 16)
    images["small steps"] = rng.integers(0, 6, (H, W), dtype=np.uint8)
    return images


@pytest.mark.parametrize("name", list(_measured_images()))
def test_texture_and_correlation_are_their_definitions(name: str) -> None:
    """The 8-bit texture share is the float definition's exactly (same pixels), and the
    correlation from variances is the float64 definition's to 1e-9."""
    gray = _measured_images()[name]
    assert B.textured_pct(gray) == _float_textured(gray)
    assert B.correlation(gray) == pytest.approx(_float_correlation(gray), abs=1e-9)
