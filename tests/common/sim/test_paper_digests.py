"""``--planner paper`` drives exactly the paths it drove before the footprint planner came.

The digests were recorded from the code of commit 8c275e8 (before any planner work), with
the paper's configuration in process (the same functions the disparity and decide services
call), 20 s at 5 fps in lockstep, sim-bench's random worlds. A change that moves one pose
of the paper's runs by one bit changes its digest.
"""

from __future__ import annotations

import pytest

from stereonav.common.sim.run import InProcessLink, SimParams, local_decider, run
from stereonav.common.sim.world import random_world

#: seed -> (path digest, collided, distance_m, frames), recorded from commit 8c275e8
PINNED = {
    1: ("3a285b167fbeac30", True, 1.92375, 33),
    3: ("0228dd02905782c6", True, 2.370693, 41),
}


@pytest.mark.slow     # two closed-loop runs with the stereo method: tens of seconds of CPU
@pytest.mark.parametrize("seed", sorted(PINNED))
def test_the_paper_configuration_drives_the_paths_it_drove_before(seed: int) -> None:
    world = random_world(seed)
    result = run(world, InProcessLink(local_decider(world=world)),
                 SimParams(duration_s=20.0, fps=5.0))
    s = result.summary
    assert (s.path_digest, s.collided, s.distance_m, s.frames) == PINNED[seed]
