from __future__ import annotations

import pytest

from stereonav.common.wire import keys


def test_topic_keys():
    assert keys.pair_key("robot") == "stereonav/robot/pair"
    assert keys.disparity_key("r2-d2_01") == "stereonav/r2-d2_01/disparity"
    assert keys.direction_key("R7") == "stereonav/R7/direction"
    assert keys.alive_key("robot", "decide") == "stereonav/robot/alive/decide"
    assert keys.status_key("robot", "disparity") == "stereonav/robot/status/disparity"


def test_wildcard_robot_for_subscribers():
    assert keys.pair_key("*") == "stereonav/*/pair"
    assert keys.direction_key("*") == "stereonav/*/direction"
    assert keys.alive_key("*", "*") == "stereonav/*/alive/*"
    assert keys.status_key("robot", "*") == "stereonav/robot/status/*"
    assert keys.validate_robot("*", allow_wildcard=True) == "*"
    with pytest.raises(ValueError, match="bad robot id"):
        keys.validate_robot("*")


@pytest.mark.parametrize("bad", [
    "", "a/b", "**", "r*", "r$", "r?", "r#", "with space", "ü", "a" * 65, "robot\n", None, 7,
])
def test_bad_robot_ids(bad):
    with pytest.raises(ValueError):
        keys.validate_robot(bad)  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        keys.pair_key(bad)  # type: ignore[arg-type]


def test_longest_robot_id():
    robot = "a" * keys.MAX_ID_LENGTH
    assert keys.robot_of(keys.pair_key(robot)) == robot


@pytest.mark.parametrize("bad", ["", "a/b", "x*", "$x"])
def test_bad_service_names(bad):
    with pytest.raises(ValueError, match="bad service name"):
        keys.alive_key("robot", bad)
    with pytest.raises(ValueError, match="bad service name"):
        keys.status_key("robot", bad)


def test_robot_of_every_key():
    for key in (keys.pair_key("r1"), keys.disparity_key("r1"), keys.direction_key("r1"),
                keys.alive_key("r1", "camera"), keys.status_key("r1", "decide")):
        assert keys.robot_of(key) == "r1"
    assert keys.topic_of("stereonav/r1/disparity") == "disparity"
    assert keys.topic_of("stereonav/r1/alive/camera") == "alive"
    assert keys.service_of("stereonav/r1/status/decide") == "decide"
    with pytest.raises(ValueError, match="not an alive/status key"):
        keys.service_of("stereonav/r1/pair")


@pytest.mark.parametrize("bad", [
    "stereonav/r1", "stereonav/r1/image", "other/r1/pair", "stereonav/r1/pair/extra",
    "stereonav/r1/alive", "stereonav/r1/status/", "stereonav//pair", "stereonav/*/pair",
    "stereonav/a b/pair",
])
def test_robot_of_rejects_foreign_keys(bad):
    with pytest.raises(ValueError):
        keys.robot_of(bad)


def test_each_instance_has_its_own_alive_key():
    key = keys.alive_key("r1", "disparity", "3f5281b81a85a20e9b1e5a4e6b7ba7b6")
    assert key == "stereonav/r1/alive/disparity/3f5281b81a85a20e9b1e5a4e6b7ba7b6"
    assert (keys.robot_of(key), keys.service_of(key), keys.topic_of(key)) == (
        "r1", "disparity", "alive")
    assert keys.service_token(key) == "stereonav/r1/alive/disparity"
    assert keys.service_token("stereonav/r1/alive/camera") == "stereonav/r1/alive/camera"
    assert keys.alive_pattern("r1", "disparity") == "stereonav/r1/alive/disparity/**"
    assert keys.alive_pattern() == "stereonav/*/alive/*/**"
    with pytest.raises(keys.KeyExprError, match="instance"):
        keys.alive_key("r1", "disparity", "a/b")
    with pytest.raises(keys.KeyExprError):
        keys.service_token("stereonav/r1/pair")
