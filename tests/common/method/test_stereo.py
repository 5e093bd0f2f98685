"""method/stereo.py against the float64 reference (tests/common/stereo_reference.py)."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import cv2
import numpy as np
import pytest

from stereonav.common.datasets.evaluation import decode_ground_truth, evaluate
from stereonav.common.method import stereo
from stereonav.common.method.stereo import StereoParams, compute_disparity, enhance, warm_up
from tests.common.method import stereo_reference as ref

ROOT = Path(__file__).resolve().parents[3]
MIDDLEBURY = ROOT / "tests" / "data" / "middlebury"

#: minimum share of pixels where the fast implementation equals the reference
AGREEMENT = 0.999


def textured_pair(h: int, w: int, seed: int, channels: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A random blocky texture seen at two depths: disparity 3 (left half), 9 (right half)."""
    rng = np.random.default_rng(seed)
    small = rng.integers(0, 256, (h // 2 + 2, (w + 20) // 2 + 2), dtype=np.uint8)
    tex = cv2.resize(small, (small.shape[1] * 2, small.shape[0] * 2),
                     interpolation=cv2.INTER_LINEAR)[:h, : w + 20].astype(int)
    tex = np.clip(tex + rng.integers(-6, 7, tex.shape), 0, 255).astype(np.uint8)
    left = tex[:, 8 : 8 + w].copy()
    right = np.empty_like(left)
    half = w // 2
    # left x matches right x - d: right[x] = tex[8 + x + d]
    right[:, :half] = tex[:, 8 + 3 : 8 + 3 + half]
    right[:, half:] = tex[:, 8 + 9 + half : 8 + 9 + w]
    if channels == 3:
        tint = rng.integers(0, 40, 3)
        left = np.clip(left[..., None].astype(int) + tint, 0, 255).astype(np.uint8)
        right = np.clip(right[..., None].astype(int) + tint, 0, 255).astype(np.uint8)
    return left, right


def agreement(a: np.ndarray, b: np.ndarray) -> float:
    assert a.shape == b.shape
    return float((a == b).mean())


def load_pair(name: str):
    files = {
        "tsukuba": ("scene1.row3.col3.ppm", "scene1.row3.col4.ppm", "truedisp.row3.col3.pgm", 16),
        "venus": ("im2.ppm", "im6.ppm", "disp2.pgm", 8),
        "teddy": ("im2.png", "im6.png", "disp2.pgm", 4),
    }[name]
    folder = MIDDLEBURY / name
    left = cv2.imread(str(folder / files[0]), cv2.IMREAD_COLOR)
    right = cv2.imread(str(folder / files[1]), cv2.IMREAD_COLOR)
    gt = decode_ground_truth(cv2.imread(str(folder / files[2]), cv2.IMREAD_GRAYSCALE), files[3])
    nonocc = cv2.imread(str(folder / "masks" / "nonocc.png"), cv2.IMREAD_GRAYSCALE)
    allm = cv2.imread(str(folder / "masks" / "all.png"), cv2.IMREAD_GRAYSCALE)
    assert left is not None and right is not None
    return left, right, gt, nonocc, allm


# --------------------------------------------------------------------------- parameters


def test_default_params_are_the_papers():
    p = StereoParams()
    assert (p.max_disparity, p.window, p.truncation, p.log_sigma, p.enhance) == (
        64, 19, 0.04, 2.0, True)
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.window = 5  # type: ignore[misc]


@pytest.mark.parametrize(
    ("field", "value", "words"),
    [
        ("max_disparity", 0, "max_disparity"),
        ("max_disparity", 257, "between 1 and 256"),
        ("max_disparity", 2.5, "integer"),
        ("window", 4, "odd"),
        ("window", 1, ">= 3"),
        ("truncation", 0.0, "(0, 1]"),
        ("truncation", 1.5, "truncation"),
        ("log_sigma", 0.0, "log_sigma"),
        ("log_sigma", -1.0, "> 0"),
    ],
)
def test_bad_params_raise_value_error_naming_the_field(field, value, words):
    with pytest.raises(ValueError, match=None) as info:
        StereoParams(**{field: value})
    assert words in str(info.value)


def test_aggregation_weights_are_the_gaussian_of_the_method():
    w = stereo.aggregation_weights(19)
    k = np.arange(-9, 10)
    expected = np.exp(-(k**2) / 18.0)
    np.testing.assert_allclose(w, expected / expected.sum(), rtol=1e-12)
    assert w.sum() == pytest.approx(1.0)
    # window 7: radius 3, sigma 1
    w7 = stereo.aggregation_weights(7)
    np.testing.assert_allclose(w7[3:5] / w7[3], [1.0, np.exp(-0.5)])


def test_log_kernels_match_scipy_sampling():
    g, g2 = stereo.log_kernels(2.0)
    assert len(g) == 17  # radius round(4 sigma) = 8
    assert g.sum() == pytest.approx(1.0)
    x = np.arange(-8, 9)
    np.testing.assert_allclose(g2, g * (x**2 - 4) / 16)


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    ("left", "right", "words"),
    [
        (np.zeros((40, 100), np.uint8), np.zeros((40, 101), np.uint8), "same shape"),
        (np.zeros((40, 100), np.float32), np.zeros((40, 100), np.float32), "uint8"),
        (np.zeros((40, 100), np.uint16), np.zeros((40, 100), np.uint16), "uint8"),
        (np.zeros((40, 100, 4), np.uint8), np.zeros((40, 100, 4), np.uint8), "BGR"),
        (np.zeros(100, np.uint8), np.zeros(100, np.uint8), "2-D"),
        (np.zeros((40, 82), np.uint8), np.zeros((40, 82), np.uint8),
         "narrower than max_disparity + window = 83"),
        ([[1, 2]], [[1, 2]], "numpy array"),
    ],
)
def test_bad_input_raises_value_error_saying_what_to_change(left, right, words):
    with pytest.raises(ValueError) as info:
        compute_disparity(left, right)
    assert words in str(info.value)


def test_params_must_be_stereo_params():
    img = np.zeros((30, 100), np.uint8)
    with pytest.raises(ValueError, match="StereoParams"):
        compute_disparity(img, img, {"max_disparity": 16})  # type: ignore[arg-type]


def test_narrowest_accepted_image_works():
    p = StereoParams(max_disparity=8, window=5)
    left, right = textured_pair(12, 13, seed=1)
    out = compute_disparity(left, right, p)
    assert out.shape == (12, 13)
    assert agreement(out, ref.disparity(left, right, 8, window=5)) >= 0.99


# --------------------------------------------------------------------------- output


def test_output_is_uint8_in_range_and_recovers_the_shift():
    left, right = textured_pair(60, 160, seed=2)
    out = compute_disparity(left, right, StereoParams(max_disparity=16))
    assert out.dtype == np.uint8 and out.shape == (60, 160)
    assert out.max() <= 15
    inner = out[12:-12]
    assert (inner[:, 30:70] == 3).mean() > 0.95
    assert (inner[:, 90:150] == 9).mean() > 0.95


def test_max_disparity_256_fits_uint8():
    left, right = textured_pair(24, 300, seed=3)
    out = compute_disparity(left, right, StereoParams(max_disparity=256, window=5))
    assert out.dtype == np.uint8
    assert int(out.max()) <= 255


# --------------------------------------------------------------------------- vs reference


@pytest.mark.parametrize(
    ("h", "w", "d", "window", "enh", "seed"),
    [
        (48, 120, 16, 19, True, 10),
        (37, 101, 24, 19, False, 11),
        (64, 96, 8, 7, True, 12),
        (30, 90, 32, 5, False, 13),
        (41, 150, 20, 21, True, 14),  # radius 10: the generic (not unrolled) kernel
        (25, 80, 1, 3, True, 15),
        (70, 140, 64, 19, True, 16),
    ],
)
def test_equals_float64_reference_on_random_pairs(h, w, d, window, enh, seed):
    left, right = textured_pair(h, w, seed)
    params = StereoParams(max_disparity=d, window=window, enhance=enh)
    expected = ref.disparity(left, right, d, window=window, enhance_images=enh)
    assert agreement(compute_disparity(left, right, params), expected) >= AGREEMENT


def test_equals_reference_on_pure_noise():
    rng = np.random.default_rng(20)
    left = rng.integers(0, 256, (50, 110), dtype=np.uint8)
    right = rng.integers(0, 256, (50, 110), dtype=np.uint8)
    expected = ref.disparity(left, right, 32)
    assert agreement(compute_disparity(left, right, StereoParams(max_disparity=32)),
                     expected) >= AGREEMENT


def test_non_contiguous_views_and_bgr_input():
    big_l, big_r = textured_pair(90, 260, seed=21, channels=3)
    # strided views: every other row, a column window, one channel order flip
    left = big_l[::2, 10:230]
    right = big_r[::2, 10:230]
    assert not left.flags.c_contiguous
    params = StereoParams(max_disparity=16)
    expected = ref.disparity(np.ascontiguousarray(left), np.ascontiguousarray(right), 16)
    assert agreement(compute_disparity(left, right, params), expected) >= AGREEMENT
    gray_l = cv2.cvtColor(np.ascontiguousarray(left), cv2.COLOR_BGR2GRAY)
    gray_r = cv2.cvtColor(np.ascontiguousarray(right), cv2.COLOR_BGR2GRAY)
    np.testing.assert_array_equal(compute_disparity(left, right, params),
                                  compute_disparity(gray_l, gray_r, params))
    # a single-channel H x W x 1 array and a transposed (Fortran-order) gray view
    np.testing.assert_array_equal(compute_disparity(gray_l[..., None], gray_r[..., None], params),
                                  compute_disparity(gray_l, gray_r, params))
    gl_t = np.asfortranarray(gray_l)
    np.testing.assert_array_equal(compute_disparity(gl_t, gray_r, params),
                                  compute_disparity(gray_l, gray_r, params))


def test_inputs_are_not_modified():
    left, right = textured_pair(40, 120, seed=22)
    l0, r0 = left.copy(), right.copy()
    compute_disparity(left, right, StereoParams(max_disparity=16))
    np.testing.assert_array_equal(left, l0)
    np.testing.assert_array_equal(right, r0)


def test_opencv_fallback_equals_reference():
    left, right = textured_pair(40, 120, seed=23)
    params = StereoParams(max_disparity=16)
    lg, rg = stereo._enhance_opencv(left, *stereo.log_kernels(2.0)), stereo._enhance_opencv(
        right, *stereo.log_kernels(2.0))
    np.testing.assert_array_equal(lg, ref.enhance(left))
    out = stereo._disparity_opencv(lg, rg, params)
    assert agreement(out, ref.disparity(left, right, 16)) >= AGREEMENT


# --------------------------------------------------------------------------- enhancement


@pytest.mark.parametrize("name", ["tsukuba", "venus", "teddy"])
def test_enhancement_equals_reference_on_real_images(name):
    left = cv2.cvtColor(load_pair(name)[0], cv2.COLOR_BGR2GRAY)
    expected_edges = ref.edges(left)
    out = enhance(left)
    got_edges = out == 255
    # float32 vs float64: a sign can differ only where the response is ~0
    assert (got_edges == (expected_edges | (left == 255))).mean() >= 0.9999
    np.testing.assert_array_equal(out[~got_edges], left[~got_edges])
    share = float(expected_edges.mean())
    assert 0.15 < share < 0.25, share  # "about a fifth of the pixels become edges"


def test_enhancement_rule_on_a_step():
    img = np.full((20, 40), 50, np.uint8)
    img[:, 20:] = 200
    out = enhance(img)
    edge_cols = np.flatnonzero((out == 255).all(axis=0))
    assert list(edge_cols) == list(np.flatnonzero(ref.edges(img).all(axis=0)))
    # the step (between columns 19 and 20) is marked on its left pixel; with the zero
    # threshold the end of the LoG's positive lobe on the dark side (column 11) is too,
    # since a flat area responds slightly below 0 (the truncated kernel sums to < 0)
    assert list(edge_cols) == [11, 19]
    assert (out[:, :11] == 50).all() and (out[:, 20:] == 200).all()
    assert not (out[:, 12:19] == 255).any()


def test_enhance_rejects_bad_input():
    with pytest.raises(ValueError, match="uint8"):
        enhance(np.zeros((10, 10), np.float32))


# --------------------------------------------------------------------------- Middlebury


@pytest.mark.parametrize(
    ("name", "d", "floor"),
    [("tsukuba", 16, 7.0), ("venus", 32, 9.5), ("teddy", 64, 15.0)],
)
def test_middlebury_bad1_floors(name, d, floor):
    left, right, gt, nonocc, allm = load_pair(name)
    disp = compute_disparity(left, right, StereoParams(max_disparity=d))
    scores = evaluate(disp, gt, nonocc, allm)
    assert scores.nonocc.bad[1.0] <= floor
    assert scores.nonocc.density == 100.0
    assert scores.all.bad[1.0] >= scores.nonocc.bad[1.0]


@pytest.mark.parametrize(
    ("name", "d", "crop"),
    [
        ("tsukuba", 16, (slice(None), slice(None))),
        ("venus", 32, (slice(100, 260), slice(None))),
        ("teddy", 64, (slice(120, 240), slice(None))),
    ],
)
def test_middlebury_equals_reference(name, d, crop):
    left, right = (img[crop] for img in load_pair(name)[:2])
    expected = ref.disparity(left, right, d)
    assert agreement(compute_disparity(left, right, StereoParams(max_disparity=d)),
                     expected) >= AGREEMENT


# --------------------------------------------------------------------------- process


def test_warm_up_runs_for_several_params():
    warm_up()
    warm_up(StereoParams(max_disparity=16, window=5, enhance=False))


@pytest.mark.parametrize("floats", [1, 1001, 4096])
def test_kernel_scratch_rows_start_on_a_cache_line(floats):
    # the exact kernel's 32-byte loads straddle two cache lines when its buffer is only
    # numpy's 16-byte aligned (1.5 x the vertical pass's time on Zen 3)
    with stereo._LOCK:
        buf = stereo._scratch("alignment-test", floats)
        stereo._SCRATCH.pop(("alignment-test", stereo._threads(), floats))
    assert buf.dtype == np.float32 and buf.shape[0] == stereo._threads()
    assert buf.shape[1] >= floats
    assert all(row.ctypes.data % stereo.SCRATCH_ALIGN == 0 for row in buf)


@pytest.mark.slow
def test_peak_memory_of_one_640x480_pair_at_d128_in_a_fresh_process():
    code = textwrap.dedent(
        """
        import json, resource, sys
        import numpy as np
        from stereonav.common.method.stereo import StereoParams, compute_disparity
        rng = np.random.default_rng(0)
        left = rng.integers(0, 256, (480, 640), dtype=np.uint8)
        right = np.roll(left, -7, axis=1)
        out = compute_disparity(left, right, StereoParams(max_disparity=128))
        hwm = 0
        for line in open("/proc/self/status"):
            if line.startswith("VmHWM:"):
                hwm = int(line.split()[1])
        mode = int(np.bincount(out[20:-20, 150:-20].ravel()).argmax())
        print(json.dumps({"vmhwm_kb": hwm, "mode": mode}))
        """
    )
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                          text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result["mode"] == 7
    assert 0 < result["vmhwm_kb"] < 250 * 1024, result


def test_concurrent_calls_from_threads_give_the_same_map():
    from concurrent.futures import ThreadPoolExecutor

    left, right = textured_pair(60, 160, seed=30)
    params = StereoParams(max_disparity=16)
    expected = compute_disparity(left, right, params)
    with ThreadPoolExecutor(4) as pool:
        results = list(pool.map(lambda _: compute_disparity(left, right, params), range(8)))
    for out in results:
        np.testing.assert_array_equal(out, expected)


def test_without_numba_the_opencv_path_gives_the_same_map(monkeypatch):
    left, right = textured_pair(40, 120, seed=31)
    params = StereoParams(max_disparity=16)
    fast = compute_disparity(left, right, params)
    monkeypatch.setattr(stereo, "_KERNELS", None)
    monkeypatch.setattr(stereo, "_KERNELS_TRIED", True)
    slow = compute_disparity(left, right, params)
    assert agreement(slow, fast) >= AGREEMENT
    assert agreement(slow, ref.disparity(left, right, 16)) >= AGREEMENT


def test_differences_from_the_reference_are_only_near_ties():
    # window 3 on noise: the 3 x 3 weights make exact ties in the reals common, which
    # float64 and float32 break differently; everywhere else the maps agree
    rng = np.random.default_rng(5)
    differing = 0
    for _ in range(6):
        left = rng.integers(0, 256, (16, 60), dtype=np.uint8)
        right = rng.integers(0, 256, (16, 60), dtype=np.uint8)
        params = StereoParams(max_disparity=10, window=3)
        got = compute_disparity(left, right, params)
        expected = ref.disparity(left, right, 10, window=3)
        ys, xs = np.nonzero(got != expected)
        differing += len(ys)
        if len(ys):
            vol = np.stack([agg for _, agg in ref.aggregated_costs(
                ref.enhance(left), ref.enhance(right), 10, 3)])
            ours, theirs = vol[got[ys, xs], ys, xs], vol[expected[ys, xs], ys, xs]
            np.testing.assert_allclose(ours, theirs, rtol=1e-6)
    assert differing < 0.01 * 6 * 16 * 60


@pytest.mark.parametrize("h", [1, 2, 3, 5, 20, 21])
def test_short_images_and_odd_band_heights_equal_the_reference(h):
    # the unrolled kernel pairs output rows: bands of 1 or an odd number of rows end on a
    # single row
    left, right = textured_pair(h, 90, seed=40 + h)
    expected = ref.disparity(left, right, 12)
    assert agreement(compute_disparity(left, right, StereoParams(max_disparity=12)),
                     expected) >= AGREEMENT


@pytest.mark.parametrize("threads", [1, 2, 3, 7])
def test_any_thread_count_gives_the_same_map(monkeypatch, threads):
    left, right = textured_pair(70, 130, seed=41)
    params = StereoParams(max_disparity=16)
    expected = compute_disparity(left, right, params)
    expected_enhanced = enhance(left)
    monkeypatch.setattr(stereo, "_threads", lambda: threads)
    np.testing.assert_array_equal(compute_disparity(left, right, params), expected)
    np.testing.assert_array_equal(enhance(left), expected_enhanced)


def test_images_wider_than_the_unrolled_kernel_use_the_generic_one(monkeypatch):
    kernels = stereo._kernels()
    assert kernels is not None
    left, right = textured_pair(30, 150, seed=42)
    params = StereoParams(max_disparity=16)
    unrolled = compute_disparity(left, right, params)
    calls = []
    generic = kernels.wta_generic_tasks
    monkeypatch.setattr(kernels, "wta_generic_tasks",
                        lambda *a: calls.append(1) or generic(*a))
    monkeypatch.setattr(kernels, "UNROLLED_MAX_WIDTH", 149)
    wide = compute_disparity(left, right, params)
    assert calls
    assert agreement(wide, unrolled) >= AGREEMENT
    assert agreement(wide, ref.disparity(left, right, 16)) >= AGREEMENT


@pytest.mark.parametrize("sigma", [1.0, 1.5, 2.0, 3.0])  # radius 4, 6: zero-padded; 12: generic
def test_enhancement_equals_reference_for_other_sigmas(sigma):
    gray = cv2.cvtColor(load_pair("venus")[0], cv2.COLOR_BGR2GRAY)
    expected_edges = ref.edges(gray, sigma)
    out = enhance(gray, sigma)
    assert ((out == 255) == (expected_edges | (gray == 255))).mean() >= 0.9999
    left, right = textured_pair(40, 120, seed=43)
    params = StereoParams(max_disparity=16, log_sigma=sigma)
    assert agreement(compute_disparity(left, right, params),
                     ref.disparity(left, right, 16, log_sigma=sigma)) >= AGREEMENT


@pytest.mark.slow
@pytest.mark.skipif(not hasattr(__import__("os"), "fork"), reason="needs os.fork")
def test_a_forked_child_computes_the_same_map():
    # the parent's thread pool does not survive fork(): the child must build its own
    import multiprocessing

    left, right = textured_pair(60, 160, seed=44)
    params = StereoParams(max_disparity=16)
    expected = compute_disparity(left, right, params)  # the pool exists from here on
    ctx = multiprocessing.get_context("fork")
    with ctx.Pool(1) as pool:
        got = pool.apply_async(compute_disparity, (left, right, params)).get(timeout=60)
    np.testing.assert_array_equal(got, expected)


def test_read_only_input_reuses_the_warmed_up_kernels():
    # Services decode pairs as read-only np.frombuffer views; numba would compile a second
    # specialisation for them (seconds, on the first frame) unless they are normalised.
    from stereonav.common.method import _kernels as kernels

    params = StereoParams(max_disparity=16)
    warm_up(params)
    dispatchers = [getattr(kernels, name) for name in dir(kernels)
                   if hasattr(getattr(kernels, name), "signatures")]
    before = {d.__name__: len(d.signatures) for d in dispatchers}
    rng = np.random.default_rng(5)
    img = rng.integers(0, 256, (40, 80), dtype=np.uint8)
    left = np.frombuffer(img.tobytes(), np.uint8).reshape(img.shape)
    right = np.frombuffer(np.roll(img, -3, axis=1).tobytes(), np.uint8).reshape(img.shape)
    assert not left.flags.writeable
    disp = compute_disparity(left, right, params)
    after = {d.__name__: len(d.signatures) for d in dispatchers}
    assert after == before
    assert np.array_equal(disp, compute_disparity(left.copy(), right.copy(), params))


def test_timed_stages_gives_the_same_map_and_each_stage():
    left, right = textured_pair(40, 120, seed=45)
    params = StereoParams(max_disparity=16)
    disp, times = stereo.timed_stages(left, right, params)
    np.testing.assert_array_equal(disp, compute_disparity(left, right, params))
    assert set(times) == {"gray", "enhance", "match"}
    assert all(wall >= 0 and cpu >= 0 for wall, cpu in times.values())


@pytest.mark.parametrize("window", [9, 7, 5, 3])
def test_short_window_kernel_gives_the_19_tap_kernels_map_bit_for_bit(window):
    """Windows up to 9 run a kernel without the zero-padded taps' terms; each of those
    adds an exact 0.0, so the map must be the 19-tap kernel's, pixel for pixel."""
    kernels = stereo._kernels()
    if kernels is None:
        pytest.skip("numba not installed")
    left, right, *_ = load_pair("teddy")
    left = enhance(stereo.to_gray(left))
    right = enhance(stereo.to_gray(right))
    params = StereoParams(max_disparity=64, window=window)
    weights = stereo.aggregation_weights(window).astype(np.float32)
    padded = np.zeros(2 * kernels.UNROLLED_RADIUS + 1, np.float32)
    off = kernels.UNROLLED_RADIUS - window // 2
    padded[off : off + weights.size] = weights
    bands = -(-left.shape[0] // 64)
    buf = np.empty(kernels.wta_scratch_floats(64, left.shape[1], 64), np.float32)
    maps = []
    for task in (kernels.wta_tasks, kernels.wta_r4_tasks):
        out = np.empty(left.shape, np.uint8)
        task(left, right, 64, padded, np.float32(params.truncation * 255.0), bands, out, buf,
             0, bands)
        maps.append(out)
    assert np.array_equal(*maps)
    assert np.array_equal(compute_disparity(left, right, dataclasses.replace(
        params, enhance=False)), maps[0])


#: (rows, width, D, window, seed, band rows) -> sha256[:16] of the map and of every
#: pixel's winning sum (float32), recorded from the exact kernel before the disparity-lane
#: layout (main 4cfda4e, pixels in the vector lanes, one disparity at a time)
KERNEL_DIGESTS = {
    (40, 101, 13, 19, 1, 40): ("43844a124b958284", "96230b3b1c458e24"),
    (33, 129, 100, 19, 2, 16): ("dc9d0d1d217cd27f", "e761b3165188843a"),
    (25, 90, 24, 11, 3, 25): ("30d6deca0ffe00ef", "5e3993b55dfc3902"),
}


@pytest.mark.parametrize("case", sorted(KERNEL_DIGESTS))
def test_the_exact_kernel_keeps_the_maps_and_sums_of_the_kernel_before_bit_for_bit(case):
    """The disparity-lane kernel reproduces the old kernel's float operations exactly: not
    only the maps (D not a multiple of 8, widths whose last column chunk is short, bands
    of 16, 25 and 40 rows) but every pixel's winning sum, bit for bit."""
    import hashlib

    kernels = stereo._kernels()
    if kernels is None:
        pytest.skip("numba not installed")
    h, w, d, window, seed, band = case
    rng = np.random.default_rng(seed)
    base = rng.integers(0, 256, (h, w + d // 3), dtype=np.uint8)
    left = enhance(base[:, d // 3 :].copy())
    right = enhance(np.clip(base[:, :w].astype(int) + rng.integers(-3, 4, (h, w)), 0,
                            255).astype(np.uint8))
    weights = stereo.aggregation_weights(window).astype(np.float32)
    padded = np.zeros(2 * kernels.UNROLLED_RADIUS + 1, np.float32)
    off = kernels.UNROLLED_RADIUS - window // 2
    padded[off : off + weights.size] = weights
    bands = -(-h // band)
    rows = -(-h // bands)
    buf = np.empty(kernels.wta_scratch_floats(rows, w, d), np.float32)
    out = np.empty((h, w), np.uint8)
    best = np.empty((h, w), np.float32)
    for b in range(bands):
        kernels.wta_tasks(left, right, d, padded, np.float32(0.04 * 255.0), bands, out, buf,
                          b, b + 1)
        y0, y1 = b * rows, min(h, (b + 1) * rows)
        layout = kernels._wta_layout(y1 - y0, w, d)
        start, stride = layout[10], layout[6]  # the running minimum's offset and row stride
        best[y0:y1] = buf[start : start + (y1 - y0) * stride].reshape(y1 - y0, stride)[:, :w]
    got = (hashlib.sha256(out.tobytes()).hexdigest()[:16],
           hashlib.sha256(best.tobytes()).hexdigest()[:16])
    assert got == KERNEL_DIGESTS[case]
