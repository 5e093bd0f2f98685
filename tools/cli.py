"""The ``stereonav`` console script: one subcommand per service and tool.

Each subcommand lives in its own module exposing ``main(argv: list[str] | None) -> int``.
The dispatcher imports only the module of the subcommand being run, so starting one
(``stereonav echo``, say) does not pay for OpenCV, numba or Zenoh it does not use.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Sequence

#: subcommand -> (module under ``stereonav.``, one-line description). ``--help`` lists them
#: in this order within the section of their package (:data:`SECTIONS`). This registry is
#: the only way the tools reach the services.
COMMANDS: dict[str, tuple[str, str]] = {
    "up": ("tools.run.up", "start the router and services a pipeline file describes"),
    "demo": ("tools.run.demo", "run router + camera + disparity + decide on the bundled sample"),
    "camera": ("services.camera", "publish stereo pairs from a folder, video, devices or MCAP"),
    "disparity": ("services.disparity", "service: pairs in, disparity maps out"),
    "decide": ("services.decide", "service: disparity maps in, directions out (fail-safe stop)"),
    "drive": ("services.drive", "service: directions in, velocity commands out (and ROS 2)"),
    "router": ("services.router", "a Zenoh router started from Python"),
    "echo": ("tools.inspect.echo", "print each direction as it arrives"),
    "status": ("tools.inspect.status", "list live services and their counters"),
    "disparity-image": ("tools.inspect.disparity_image", "disparity map and decision for one pair"),
    "bench": ("tools.bench.bench", "benchmark stereo vs OpenCV, or the whole pipeline"),
    "eval": ("tools.bench.evaluate", "Middlebury-style scores of a disparity map vs ground truth"),
    "synth": ("tools.bench.synth", "render synthetic stereo scenes with exact ground truth"),
    "certs": ("tools.run.certs", "create a CA and one TLS certificate per service"),
    "bandwidth": ("tools.bench.bandwidth", "measure the link bandwidth each pair encoding needs"),
    "laptop": ("tools.run.laptop",
               "start the laptop side (disparity and/or decide) in one command"),
    "sim": ("tools.sim.sim", "drive a simulated robot through a JSON world with the real services"),
    "sim-world": ("tools.sim.sim_world", "write a random (or the example) simulator world"),
    "sim-render": ("tools.sim.sim_render", "render the stereo pair and exact disparity at a pose"),
    "sim-bench": ("tools.sim.sim_bench", "collision-free share of rule bases over random worlds"),
    "sim-table": ("tools.sim.sim_table",
                  "run every row of the benchmark table; write its Markdown and JSON"),
    "record": ("tools.record.record", "record the bus into an MCAP file (Foxglove-ready)"),
    "replay": ("tools.record.replay", "republish every recorded topic of an MCAP file"),
    "export-ros2": ("tools.record.export_ros2",
                    "export a recording as a ROS 2 bag (rosbag2, MCAP storage)"),
    "view": ("tools.inspect.view",
             "render a run to video/PNGs, or serve a live view in the browser"),
    "plot": ("tools.inspect.plot", "plot angle, indicator, action and latency of a run"),
    "eval-run": ("tools.bench.eval_run",
                 "score a recorded run of the bundled sample against truth"),
    "calibrate": ("tools.calibrate.calibrate", "stereo calibration file from checkerboard pairs"),
    "check-rectification": ("tools.calibrate.check_rectification",
                            "vertical disparity of matched features: is the pair rectified?"),
    "foxglove": ("tools.inspect.foxglove_live", "serve the bus live to Foxglove (WebSocket)"),
}


#: the help's sections, in order: a command's section is its module's package
SECTIONS: dict[str, str] = {
    "tools.run": "run a pipeline",
    "services": "services (one process each)",
    "tools.inspect": "inspect a live or recorded bus",
    "tools.record": "record, replay and export",
    "tools.calibrate": "calibrate the camera",
    "tools.sim": "simulate the closed loop",
    "tools.bench": "measure and evaluate",
}


def section(module: str) -> str:
    """The help section of a command's module (``tools.sim.sim`` -> ``tools.sim``)."""
    package = module.rpartition(".")[0]
    return package if package in SECTIONS else "other"


def _usage() -> str:
    width = max(len(name) for name in COMMANDS)
    lines = [
        "usage: stereonav COMMAND [options]",
        "",
        "Obstacle avoidance from one stereo camera, over Zenoh.",
    ]
    titles = {**SECTIONS, "other": "other"}
    for key, title in titles.items():
        names = [name for name, (module, _) in COMMANDS.items() if section(module) == key]
        if names:
            lines += ["", f"{title}:"]
            lines += [f"  {name:<{width}}  {COMMANDS[name][1]}" for name in names]
    lines += ["", "Run 'stereonav COMMAND --help' for a command's options."]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help", "help"):
        print(_usage())
        return 0 if args else 2
    if args[0] == "--version":
        from importlib.metadata import version

        print(f"stereonav {version('stereonav')}")
        return 0
    name, rest = args[0], args[1:]
    if name not in COMMANDS:
        print(f"stereonav: unknown command {name!r}\n\n{_usage()}", file=sys.stderr)
        return 2
    module = importlib.import_module(f"stereonav.{COMMANDS[name][0]}")
    try:
        return int(module.main(rest) or 0)
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
