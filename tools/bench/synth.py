"""``stereonav synth``: render synthetic stereo sequences with exact ground truth.

Writes ``OUT_DIR/left/NNNNNN.png`` and ``OUT_DIR/right/NNNNNN.png`` (8-bit grayscale),
``OUT_DIR/disparity/NNNNNN.png`` (16-bit, value = disparity * 256, left view; or ``.npy``
float32 with ``--disparity npy``; none with ``--disparity none``) and ``OUT_DIR/manifest.json``
(camera, generator settings, and per frame the scenario, the expected action and the
ground-truth T_L/T_C/T_R with the fuzzy decision on them).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

import cv2
import numpy as np

from stereonav.common.datasets import scenes
from stereonav.common.media.errors import SourceError
from stereonav.common.media.limits import decode_image_file
from stereonav.common.runtime import process

log = logging.getLogger(__name__)

_FRAME_FILE = "[0-9][0-9][0-9][0-9][0-9][0-9].*"


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        self.print_usage(sys.stderr)
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="stereonav synth",
        description="Render rectified stereo pairs of synthetic scenes (ground plane, back "
        "wall, boxes) with exact ground-truth disparity and the expected decision.",
    )
    p.add_argument("out_dir", metavar="OUT_DIR", help="folder to write (created if needed)")
    p.add_argument(
        "--scenario",
        default="sequence",
        choices=scenes.ALL_SCENARIOS,
        help="open -> forward, left (obstacle left+centre) -> right, right -> left, "
        "front (centre only) -> forward, everywhere -> backward; sequence = all five in "
        "order (default)",
    )
    p.add_argument("--frames", type=int, default=60, help="number of frames (default 60)")
    p.add_argument("--width", type=int, default=320, help="image width (default 320)")
    p.add_argument("--height", type=int, default=240, help="image height (default 240)")
    p.add_argument(
        "--focal-px",
        type=float,
        default=None,
        help="focal length in pixels (default: 60 degree horizontal FOV, 277 at 320 wide)",
    )
    p.add_argument("--baseline-m", type=float, default=0.12, help="baseline (default 0.12)")
    p.add_argument(
        "--camera-height-m",
        type=float,
        default=None,
        help="camera height above the ground (default: at least 0.6 m, enough to keep the "
        "ground below the near threshold)",
    )
    p.add_argument(
        "--max-disparity",
        type=int,
        default=64,
        help="disparity levels D the expected actions are computed for (default 64)",
    )
    p.add_argument("--seed", type=int, default=0, help="texture seed (default 0)")
    p.add_argument(
        "--noise",
        type=float,
        default=1.5,
        help="sensor noise std in gray levels, independent per view (default 1.5; 0 = none)",
    )
    p.add_argument(
        "--disparity",
        choices=("png16", "npy", "none"),
        default="png16",
        help="ground-truth format: 16-bit PNG of d*256 (default), float32 .npy, or none",
    )
    p.add_argument("-v", "--verbose", action="count", default=0, help="more logging")
    return p


def _prepare(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise scenes.SceneError(f"{out} exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not (out / "manifest.json").is_file():
        raise scenes.SceneError(
            f"{out} is not empty and holds no manifest.json; choose an empty or new folder"
        )
    for sub in ("left", "right", "disparity"):  # stale frames of an earlier run
        for old in (out / sub).glob(_FRAME_FILE) if (out / sub).is_dir() else ():
            old.unlink()
    for sub in ("left", "right"):
        (out / sub).mkdir(parents=True, exist_ok=True)


def _write_png(path: Path, image: np.ndarray) -> None:
    if not cv2.imwrite(str(path), image, [cv2.IMWRITE_PNG_COMPRESSION, 9]):
        raise OSError(f"cannot write {path}")


def write_disparity(path: Path, disparity: np.ndarray, fmt: str) -> None:
    """Ground truth as 16-bit PNG (round(d * 256)) or float32 .npy."""
    if fmt == "npy":
        np.save(path, disparity.astype(np.float32))
    else:
        _write_png(path, np.clip(np.floor(disparity * 256.0 + 0.5), 0, 65535).astype(np.uint16))


def read_disparity(path: str | Path) -> np.ndarray:
    """A ground-truth disparity file written by synth, as float32 pixels."""
    p = Path(path)
    if p.suffix == ".npy":
        return np.load(p).astype(np.float32)
    try:
        img = decode_image_file(p)
    except SourceError as exc:
        raise scenes.SceneError(str(exc)) from None
    if img.dtype != np.uint16:
        raise scenes.SceneError(f"{p} is not a 16-bit disparity PNG")
    return img.astype(np.float32) / 256.0


def synthesize(
    out: Path,
    camera: scenes.SceneCamera,
    *,
    scenario: str,
    frames: int,
    seed: int,
    max_disparity: int,
    noise_std: float,
    disparity_format: str | None,
) -> dict:
    """Render every frame into ``out`` and write the manifest; returns the manifest."""
    plan = scenes.frame_plan(scenario, frames)
    _prepare(out)
    if disparity_format is not None:
        (out / "disparity").mkdir(exist_ok=True)
    truths = []
    for i, (name, progress) in enumerate(plan):
        scene = scenes.scenario_scene(
            name, progress, camera, max_disparity=max_disparity, seed=seed, noise_std=noise_std
        )
        r = scenes.render(scene)
        _write_png(out / "left" / f"{i:06d}.png", r.left)
        _write_png(out / "right" / f"{i:06d}.png", r.right)
        if disparity_format is not None:
            ext = "npy" if disparity_format == "npy" else "png"
            write_disparity(out / "disparity" / f"{i:06d}.{ext}", r.disparity, disparity_format)
        truth = scenes.truth_of(r.disparity, max_disparity)
        truths.append(truth)
        log.info("frame %d %s %.2f -> %s", i, name, progress, truth.action)
    manifest = scenes.build_manifest(
        camera,
        plan,
        truths,
        seed=seed,
        max_disparity=max_disparity,
        scenario=scenario,
        noise_std=noise_std,
        disparity_format=disparity_format,
    )
    (out / "manifest.json").write_text(json.dumps(manifest, indent=1) + "\n", encoding="utf-8")
    return manifest


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help (0) or a usage error (2), already printed
        return int(exc.code or 0)
    process.setup_logging(args.verbose, default=logging.WARNING)
    return process.run_main("synth", lambda: _main(args))


def _main(args: argparse.Namespace) -> int:
    if not 1 <= args.frames <= 100000:
        raise scenes.SceneError(f"--frames must be from 1 to 100000, got {args.frames}")
    if not 2 <= args.max_disparity <= 256:
        raise scenes.SceneError(
            f"--max-disparity must be from 2 to 256, got {args.max_disparity}"
        )
    if not 0.0 <= args.noise <= 50.0:
        raise scenes.SceneError(f"--noise must be from 0 to 50, got {args.noise}")
    if not 0 <= args.seed < 2**32:
        raise scenes.SceneError(f"--seed must be from 0 to 2**32-1, got {args.seed}")
    if args.baseline_m <= 0 or args.baseline_m != args.baseline_m:
        raise scenes.SceneError(f"--baseline-m must be > 0, got {args.baseline_m}")
    if not 64 <= args.width <= 4096 or not 64 <= args.height <= 4096:
        raise scenes.SceneError(
            f"--width and --height must be from 64 to 4096, got {args.width}x{args.height}"
        )
    if args.width < 2 * scenes.BORDER + 3 + args.max_disparity:
        raise scenes.SceneError(
            f"--width {args.width} is too narrow for --max-disparity {args.max_disparity}"
        )
    focal = args.focal_px if args.focal_px is not None else scenes.default_focal(args.width)
    height_m = args.camera_height_m
    if height_m is None:
        height_m = scenes.auto_camera_height(
            args.width, args.height, args.baseline_m, args.max_disparity
        )
    camera = scenes.SceneCamera(args.width, args.height, focal, args.baseline_m, height_m)
    fmt = None if args.disparity == "none" else args.disparity
    manifest = synthesize(
        Path(args.out_dir),
        camera,
        scenario=args.scenario,
        frames=args.frames,
        seed=args.seed,
        max_disparity=args.max_disparity,
        noise_std=args.noise,
        disparity_format=fmt,
    )
    counts: dict[str, int] = {}
    for fr in manifest["frames"]:
        counts[fr["expected_action"]] = counts.get(fr["expected_action"], 0) + 1
    summary = ", ".join(f"{k} {v}" for k, v in counts.items())
    print(f"wrote {len(manifest['frames'])} frames to {args.out_dir} ({summary})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
