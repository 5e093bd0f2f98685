"""deploy/foxglove/stereonav.json: every panel is placed, and shows a topic and fields that
stereonav's Foxglove channels carry (common/media/foxglove.py) for the default robot."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from stereonav.common.media import foxglove as fx
from stereonav.common.wire import keys

LAYOUT = Path(__file__).resolve().parents[2] / "deploy" / "foxglove" / "stereonav.json"


def _leaves(node: Any) -> Iterator[str]:
    if isinstance(node, str):
        yield node
    else:
        yield from _leaves(node["first"])
        yield from _leaves(node["second"])


def test_layout_places_every_panel_and_names_real_topics_and_fields() -> None:
    layout = json.loads(LAYOUT.read_text(encoding="utf-8"))
    panels = layout["configById"]
    assert sorted(_leaves(layout["layout"])) == sorted(panels)
    topics = {fx.topic_for(kind, keys.DEFAULT_ROBOT): kind for kind in fx.WHAT}
    fields = {"direction": set(fx.DIRECTION_JSON_SCHEMA["properties"]),
              "cmd_vel": set(fx.CMD_VEL_JSON_SCHEMA["properties"]),
              "odom": set(fx.ODOM_JSON_SCHEMA["properties"])}
    shown = set()
    for panel_id, config in panels.items():
        if panel_id.startswith("Image!"):
            topic = config["imageMode"]["imageTopic"]
            assert topics[topic] in ("pair", "disparity")
            shown.add(topic)
        elif panel_id.startswith("Plot!"):
            for path in config["paths"]:
                topic, field = path["value"].rsplit(".", 1)
                assert field in fields[topics[topic]], path["value"]
                shown.add(topic)
        elif panel_id.startswith("3D!"):
            for topic in config["topics"]:
                assert topics[topic] == "scan"
                shown.add(topic)
        else:
            assert topics[config["topicPath"]] == "direction"
    assert shown == set(topics)
