"""``stereonav eval-run RUN.mcap``: score a recorded run of the bundled sample against truth.

The sample's manifest gives the right action of each of its N frames; a recorded decision
with ``seq`` is about frame ``seq % N`` (the camera counts ``seq`` from 0 and loops over the
sample). Prints the share of decisions with the right action and a confusion table
(expected x decided). Stale fail-safe stops are counted apart (``--include-stale`` scores
them as the wrong action ``stop``). ``--json`` for machines;
``--min-accuracy`` turns it into a check (exit 1 below it).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from stereonav.common.datasets import scenes
from stereonav.common.errors import StereonavError, UsageError
from stereonav.common.media.recording import Recording
from stereonav.common.runtime import process
from stereonav.common.wire import messages

log = logging.getLogger(__name__)

EXPECTED = ("forward", "left", "right", "backward")
DECIDED = ("forward", "left", "right", "backward", "stop")


class EvalRunError(UsageError):
    """Bad input for ``stereonav eval-run``."""


@dataclass
class Score:
    robot: str
    frames_in_sample: int
    decisions: int = 0
    correct: int = 0
    stale: int = 0
    included_stale: bool = False
    confusion: dict[str, dict[str, int]] = field(default_factory=dict)
    per_frame: dict[int, list[str]] = field(default_factory=dict)   # sample index -> decided

    @property
    def accuracy(self) -> float:
        return self.correct / self.decisions if self.decisions else 0.0

    def missing(self) -> list[int]:
        return [i for i in range(self.frames_in_sample) if i not in self.per_frame]

    def to_json(self) -> dict[str, Any]:
        return {
            "robot": self.robot,
            "decisions": self.decisions,
            "correct": self.correct,
            "accuracy": round(self.accuracy, 6),
            "stale": self.stale,
            "stale_scored": self.included_stale,
            "frames_in_sample": self.frames_in_sample,
            "frames_decided": len(self.per_frame),
            "frames_missing": self.missing(),
            "confusion": self.confusion,
        }


def score_directions(directions: Sequence[messages.Direction], expected: Sequence[str],
                     robot: str, include_stale: bool = False) -> Score:
    """Score decisions against the expected action of frame ``seq % len(expected)``.

    Stale fail-safe stops (sent while no input arrives) are about no frame: they are only
    counted, unless ``include_stale`` scores them too (as the wrong action ``stop``)."""
    if not expected:
        raise EvalRunError("the manifest lists no frames")
    labels_e = list(dict.fromkeys([*EXPECTED, *expected]))
    labels_d = list(dict.fromkeys([*DECIDED, *(d.action for d in directions)]))
    score = Score(robot, len(expected), included_stale=include_stale,
                  confusion={e: {d: 0 for d in labels_d} for e in labels_e})
    for d in directions:
        score.stale += int(d.stale)
        if d.stale and not include_stale:
            continue
        index = d.seq % len(expected)
        want = expected[index]
        score.decisions += 1
        score.correct += int(d.action == want)
        score.confusion[want][d.action] += 1
        score.per_frame.setdefault(index, []).append(d.action)
    return score


def format_table(score: Score) -> str:
    cols = list(next(iter(score.confusion.values())).keys())
    width = max(9, *(len(c) for c in cols)) + 1
    lines = [
        f"robot {score.robot}: {score.correct}/{score.decisions} decisions right "
        f"({100 * score.accuracy:.1f} %), {score.stale} stale stops"
        f"{' (scored)' if score.included_stale else ' (not scored)'}, "
        f"{len(score.per_frame)}/{score.frames_in_sample} sample frames decided",
        "",
        "expected \\ decided".ljust(20) + "".join(c.rjust(width) for c in cols)
        + "total".rjust(width),
    ]
    for want, row in score.confusion.items():
        total = sum(row.values())
        if total == 0 and want not in EXPECTED:
            continue
        lines.append(want.ljust(20) + "".join(str(row[c]).rjust(width) for c in cols)
                     + str(total).rjust(width))
    missing = score.missing()
    if missing:
        shown = ", ".join(map(str, missing[:20])) + (" ..." if len(missing) > 20 else "")
        lines += ["", f"sample frames never decided: {shown}"]
    return "\n".join(lines)


def evaluate(path: str, manifest: str | None, robot: str | None,
             include_stale: bool = False) -> Score:
    try:
        expected = scenes.expected_actions(scenes.load_manifest(manifest))
    except scenes.SceneError as exc:
        raise EvalRunError(str(exc)) from None
    with Recording(path) as run:
        chosen = run.choose_robot(robot, "direction")
        directions = list(run.decoded(["direction"], robot=chosen))
    return score_directions(directions, expected, chosen, include_stale)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="stereonav eval-run",
        description="Share of right actions and confusion table of a recorded run of the "
                    "bundled sample (or of any synth folder, with --manifest).")
    parser.add_argument("run", metavar="RUN.mcap")
    parser.add_argument("--manifest", default=None,
                        help="synth folder or manifest.json (default: the bundled sample)")
    parser.add_argument("--robot", default=None, help="robot to score (default: the only one)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--include-stale", action="store_true",
                        help="score stale fail-safe stops too (as the wrong action 'stop')")
    parser.add_argument("--min-accuracy", type=float, default=None, metavar="X",
                        help="exit 1 when the share of right actions is below X (0..1)")
    parser.add_argument("-v", "--verbose", action="count", default=0)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    process.setup_logging(args.verbose, default=logging.WARNING)
    return process.run_main("eval-run", lambda: _main(args))


def _main(args: argparse.Namespace) -> int:
    if args.min_accuracy is not None and not 0 <= args.min_accuracy <= 1:
        raise EvalRunError("--min-accuracy must be between 0 and 1")
    score = evaluate(args.run, args.manifest, args.robot, args.include_stale)
    if args.json:
        print(json.dumps(score.to_json(), indent=2))
    else:
        print(format_table(score))
    if args.min_accuracy is not None and score.accuracy < args.min_accuracy:
        raise StereonavError(f"accuracy {score.accuracy:.3f} is below {args.min_accuracy}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
