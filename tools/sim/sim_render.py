"""``stereonav sim-render``: the stereo pair and exact disparity a world shows at a pose."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from stereonav.common.errors import UsageError
from stereonav.common.runtime.process import run_main, setup_logging
from stereonav.common.sim.render import StereoRenderer
from stereonav.common.sim.world import Pose, load_world


def parse_pose(text: str) -> Pose:
    try:
        x, y, yaw = (float(v) for v in text.split(","))
    except ValueError:
        raise UsageError(f"--pose must be X,Y,YAW_DEG (metres, degrees), got {text!r}") from None
    if not all(np.isfinite((x, y, yaw))):
        raise UsageError(f"--pose must be finite numbers, got {text!r}")
    return Pose(x, y, yaw)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="stereonav sim-render",
        description="Render a world's stereo pair at a pose: left.png, right.png and "
                    "disparity.png (16-bit, d x 256, 0 = sky), as stereonav synth writes them.")
    parser.add_argument("world", metavar="W.json")
    parser.add_argument("-o", "--output", required=True, metavar="DIR")
    parser.add_argument("--pose", metavar="X,Y,YAW_DEG",
                        help="robot pose (default: the world's start)")
    parser.add_argument("--frame", type=int, default=0,
                        help="frame number: seeds the sensor noise (default 0)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("-v", "--verbose", action="count", default=0)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    setup_logging(args.verbose)
    return run_main("sim-render", lambda: _main(args))


def _main(args: argparse.Namespace) -> int:
    import cv2

    world = load_world(args.world)
    pose = parse_pose(args.pose) if args.pose else world.robot.pose
    renderer = StereoRenderer(world)
    renderer.render(pose, args.frame)            # warm-up: texture grids, first allocations
    t0 = time.perf_counter()
    frame = renderer.render(pose, args.frame)
    ms = (time.perf_counter() - t0) * 1e3
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    disp16 = np.clip(np.round(frame.disparity * 256.0), 0, 65535).astype(np.uint16)
    for name, img in (("left", frame.left), ("right", frame.right), ("disparity", disp16)):
        if not cv2.imwrite(str(out / f"{name}.png"), img):
            raise OSError(f"cannot write {out / name}.png")
    info = {"width": world.camera.width, "height": world.camera.height,
            "pose": {"x": pose.x, "y": pose.y, "yaw_deg": pose.yaw_deg}, "ms": round(ms, 2),
            "max_disparity_px": float(frame.disparity.max()), "output": str(out)}
    if args.json:
        print(json.dumps(info))
    else:
        print(f"{info['width']} x {info['height']} at ({pose.x:g}, {pose.y:g}, "
              f"{pose.yaw_deg:g} deg) in {ms:.1f} ms; largest disparity "
              f"{info['max_disparity_px']:.2f} px; wrote {out}/left.png, right.png, "
              f"disparity.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
