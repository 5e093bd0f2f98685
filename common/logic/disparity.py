"""One stereo pair message -> one disparity message (the disparity service's logic)."""

from __future__ import annotations

import logging
import time
from dataclasses import replace

import cv2
import numpy as np

from stereonav.common.method import blindness, confidence, stereo
from stereonav.common.wire import images, messages
from stereonav.common.wire.messages import Disparity, MessageError, Pair, View

log = logging.getLogger(__name__)


# --------------------------------------------------------------------------- disparity

DEFAULT_STEREO = stereo.StereoParams()
#: what ``process_pair`` does with pixels the stereo cannot match: ``paper`` keeps the
#: method's value (usually small: "far"), ``near`` sets them to D - 1 (nearest)
UNKNOWN = ("paper", "near")


def check_key_robot(kind: str, msg_robot: str, key_robot: str) -> None:
    """A message must name the robot whose key it came on (else ``bad_field``)."""
    if msg_robot != key_robot:
        raise MessageError("bad_field", f"{kind} of robot {msg_robot!r} published on robot "
                                        f"{key_robot!r}'s key")


#: the ``--scale`` values the disparity service takes (1: full resolution)
SCALES = (1.0, 0.5, 0.25)


def check_scale(scale: float) -> float:
    """``scale`` if it is one of :data:`SCALES`, else ``ValueError`` naming them."""
    if scale not in SCALES:
        raise ValueError(f"--scale must be one of {', '.join(f'{s:g}' for s in SCALES)}, "
                         f"got {scale:g}")
    return float(scale)


def downscaled_disparity(left: np.ndarray, right: np.ndarray, params: stereo.StereoParams,
                         scale: float) -> np.ndarray:
    """The disparity map of the pair downscaled by ``scale`` (0.5: half the width and
    height, a quarter of the pixels; max disparity scaled alike, at least 1), brought back
    to the full size and to full-resolution disparity units (nearest neighbour, values
    x 1 / scale, at most D - 1): the same message, so thresholds in pixels or metres
    mean what they mean at full resolution; the map is coarser (steps of 1 / scale px).
    ``scale`` 1 is :func:`stereo.compute_disparity` itself."""
    if scale == 1.0:
        return stereo.compute_disparity(left, right, params)
    h, w = left.shape[:2]
    size = (max(1, round(w * scale)), max(1, round(h * scale)))
    small = replace(params, max_disparity=max(1, round(params.max_disparity * scale)))
    disp = stereo.compute_disparity(cv2.resize(left, size, interpolation=cv2.INTER_AREA),
                                    cv2.resize(right, size, interpolation=cv2.INTER_AREA),
                                    small)
    up = cv2.resize(disp, (w, h), interpolation=cv2.INTER_NEAREST).astype(np.float32)
    return np.minimum(np.rint(up * np.float32(w / size[0])),
                      params.max_disparity - 1).astype(np.uint8)


def process_pair(pair: Pair, params: stereo.StereoParams = DEFAULT_STEREO, *,
                 max_size: tuple[int, int] = (messages.DEFAULT_MAX_WIDTH,
                                             messages.DEFAULT_MAX_HEIGHT),
                 unknown: str = "paper", scale: float = 1.0) -> Disparity:
    """Disparity message of one pair (same robot, seq, stamp_ns and camera).

    ``timings_ms`` holds ``decode`` (payload images -> arrays), ``stereo`` (the disparity
    computation), ``confidence`` (with ``unknown="near"``: the left-right check, see
    :mod:`stereonav.common.method.confidence`), ``view`` (the blindness measures,
    :mod:`stereonav.common.method.blindness`, carried as the message's ``view``) and
    ``total``. Raises
    :class:`MessageError` when the pair's images cannot be used (sizes, encoding, too
    large, too small for the parameters: ``bad_field``). ``scale`` < 1: the map is
    computed from the downscaled pair (:func:`downscaled_disparity`).
    """
    if unknown not in UNKNOWN:
        raise ValueError(f"unknown must be one of {', '.join(UNKNOWN)}, got {unknown!r}")
    check_scale(scale)
    t0 = time.perf_counter()
    left, right = images.pair_images(pair, max_size=max_size)
    t1 = time.perf_counter()
    try:
        disp = downscaled_disparity(left, right, params, scale)
    except ValueError as exc:  # e.g. an image narrower than max_disparity
        raise MessageError("bad_field", f"pair unusable for stereo: {exc}") from None
    t2 = time.perf_counter()
    timings = {"decode": (t1 - t0) * 1e3, "stereo": (t2 - t1) * 1e3}
    mask = None
    if unknown == "near":
        mask = confidence.unknown_mask(left, right, params, disparity=disp)
        disp = disp.copy()
        disp[mask] = params.max_disparity - 1
        t3 = time.perf_counter()
        timings["confidence"] = (t3 - t2) * 1e3
        t2 = t3
    view = _view(left, right, params, mask)
    t3 = time.perf_counter()
    timings["view"] = (t3 - t2) * 1e3
    timings["total"] = (t3 - t0) * 1e3
    return images.disparity_from_array(
        disp, robot=pair.robot, seq=pair.seq, stamp_ns=pair.stamp_ns,
        max_disparity=params.max_disparity, timings_ms=timings, camera=pair.camera,
        view=view)


def _view(left: np.ndarray, right: np.ndarray, params: stereo.StereoParams,
          mask: np.ndarray | None) -> View | None:
    """The blindness measures (decide's default border); None when the pair is too small
    for the windows (decide then judges the map alone)."""
    try:
        q = blindness.view_quality(left, right, params, unknown=mask)
    except ValueError:
        return None
    return View(round(q.textured_pct, 2), round(q.confident_pct, 2),
                round(max(-1.0, min(1.0, q.correlation)), 3))


