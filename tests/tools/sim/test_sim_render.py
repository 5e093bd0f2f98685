"""stereonav sim-render: the pair and the exact disparity as files."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from stereonav.common.sim.render import StereoRenderer
from stereonav.common.sim.world import Pose, random_world, save_world
from stereonav.tools.sim import sim_render


def test_render_writes_the_pair_and_16_bit_disparity(tmp_path: Path, capsys) -> None:
    world = random_world(1, 4)
    save_world(world, tmp_path / "w.json")
    assert sim_render.main([str(tmp_path / "w.json"), "-o", str(tmp_path / "out"),
                            "--pose", "0.5,0.2,10", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["pose"] == {"x": 0.5, "y": 0.2, "yaw_deg": 10.0}
    frame = StereoRenderer(world).render(Pose(0.5, 0.2, 10.0))
    left = cv2.imread(str(tmp_path / "out" / "left.png"), cv2.IMREAD_UNCHANGED)
    disp = cv2.imread(str(tmp_path / "out" / "disparity.png"), cv2.IMREAD_UNCHANGED)
    assert np.array_equal(left, frame.left) and disp.dtype == np.uint16
    assert np.abs(disp / 256.0 - frame.disparity).max() <= 1 / 512 + 1e-6
    assert sim_render.main([str(tmp_path / "w.json"), "-o", str(tmp_path / "o"),
                            "--pose", "1,2"]) == 2
    assert "--pose must be X,Y,YAW_DEG" in capsys.readouterr().err
