"""rmw_zenoh's keys, tokens, QoS strings and attachments, against its design document's
own examples (github.com/ros2/rmw_zenoh docs/design.md) and zenoh-ext's serializer."""

from __future__ import annotations

import struct

import pytest

from stereonav.common.errors import UsageError
from stereonav.common.ros2 import cdr
from stereonav.common.ros2 import rmw_zenoh as R
from stereonav.common.ros2.errors import CdrError

STRING_HASH = "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
STRING = "std_msgs::msg::dds_::String_"


def test_data_keys_match_the_design_document() -> None:
    assert R.data_key(0, "chatter", STRING, STRING_HASH) == f"0/chatter/{STRING}/{STRING_HASH}"
    assert R.data_key(0, R.qualified_topic("chatter", "/robot1"), STRING, STRING_HASH) == \
        f"0/robot1/chatter/{STRING}/{STRING_HASH}"
    assert R.data_key(0, "/cmd_vel", cdr.TWIST.dds_name, cdr.TWIST.type_hash) == \
        ("0/cmd_vel/geometry_msgs::msg::dds_::Twist_/"
         "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a")
    assert R.data_key_any_hash(3, "/stereo/left/image_raw", cdr.IMAGE.dds_name) == \
        "3/stereo/left/image_raw/sensor_msgs::msg::dds_::Image_/*"


def test_tokens_match_the_design_document() -> None:
    listener = R.Node(domain=2, zid="aac3178e146ba6f1fc6e6a4085e77f21", name="listener")
    assert listener.token() == "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/0/NN/%/%/listener"
    talker = R.Node(domain=2, zid="8b20917502ee955ac4476e0266340d5c", name="talker")
    assert R.entity_token(talker, 10, R.PUBLISHER, "chatter", STRING, STRING_HASH,
                          R.Qos(depth=7)) == (
        "@ros2_lv/2/8b20917502ee955ac4476e0266340d5c/0/10/MP/%/%/talker/%chatter/"
        f"{STRING}/{STRING_HASH}/::,7:,:,:,,")
    assert R.entity_token(listener, 10, R.SUBSCRIPTION, "chatter", STRING, STRING_HASH,
                          R.Qos(depth=10)) == (
        "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/10/MS/%/%/listener/%chatter/"
        f"{STRING}/{STRING_HASH}/::,10:,:,:,,")


def test_namespaced_node_and_qos_variants() -> None:
    node = R.Node(domain=0, zid="1f", name="stereonav_drive", namespace="robot1")
    assert node.namespace == "/robot1"
    assert node.token() == "@ros2_lv/0/1f/0/0/NN/%/%robot1/stereonav_drive"
    token = R.entity_token(node, 1, R.PUBLISHER, "cmd_vel", "T_", "H",
                           R.Qos("best_effort", 42))
    assert token == ("@ros2_lv/0/1f/0/1/MP/%/%robot1/stereonav_drive/%robot1%cmd_vel/T_/H/"
                     "2::,:,:,:,,")
    assert R.bridge_key("cmd_vel", "/robot1") == "robot1/cmd_vel"
    assert R.bridge_key("/cmd_vel") == "cmd_vel"


@pytest.mark.parametrize("bad", ["", "2cmd", "cmd vel", "a//b", "a/", "cmd__vel", "~/x"])
def test_bad_topic_names_are_usage_errors(bad: str) -> None:
    with pytest.raises(UsageError, match="topic name"):
        R.qualified_topic(bad)


def test_bad_node_domain_qos() -> None:
    with pytest.raises(UsageError, match="node name"):
        R.Node(domain=0, zid="1f", name="9lives")
    with pytest.raises(UsageError, match="ROS_DOMAIN_ID"):
        R.Node(domain=233, zid="1f", name="n")
    with pytest.raises(UsageError, match="depth"):
        R.Qos(depth=0)
    with pytest.raises(UsageError, match="reliability"):
        R.Qos("sometimes")


# GIDs that rmw_zenoh's own hash gives, captured from its C++ ``simplified_XXH3_128bits``
# (rmw_zenoh_cpp/src/detail/simplified_xxhash3.cpp) by a public ROS-on-Zenoh codec's reference
# test (RaftRuntime's ZenohROSIdentity test), stored there low64 then high64 as rmw_zenoh's
# Entity constructor memcpy's them: three tokens of three lengths (medium-size path).
_ZID = "aac3178e146ba6f1fc6e6a4085e77f21"
CAPTURED_GIDS = {
    f"@ros2_lv/23/{_ZID}/0/1/MP/%/%raft_test/raft_fixture/%raft_test%chatter/{STRING}/"
    f"{STRING_HASH}/2::,5:,:,:,,": "e4f56c26790a63265397a613657e3aab",
    f"@ros2_lv/23/{_ZID}/0/2/MS/%/%raft_test/raft_fixture/%raft_test%chatter/{STRING}/"
    f"{STRING_HASH}/2::,5:,:,:,,": "3747c389aa1c3b32ca6f32a904ff7c18",
    f"@ros2_lv/0/1/0/0/MP/%/%/a/%b/a::msg::dds_::B_/{STRING_HASH}/::,:,:,:,,":
        "d6944d1f878b2ccca940730c04a67353",
}


@pytest.mark.parametrize("token", sorted(CAPTURED_GIDS))
def test_gid_equals_rmw_zenohs_own_hash(token: str) -> None:
    assert R.gid_of(token).hex() == CAPTURED_GIDS[token]


def test_gid_tokens_are_built_as_rmw_zenoh_builds_them() -> None:
    """The captured publisher and subscription tokens come out of entity_token, so the GID of
    a stereonav entity is the one a ROS 2 node computes from its token."""
    node = R.Node(domain=23, zid=_ZID, name="raft_fixture", namespace="/raft_test")
    qos = R.Qos("best_effort", 5)
    pub = R.entity_token(node, 1, R.PUBLISHER, "chatter", STRING, STRING_HASH, qos)
    sub = R.entity_token(node, 2, R.SUBSCRIPTION, "chatter", STRING, STRING_HASH, qos)
    assert R.gid_of(pub).hex() == "e4f56c26790a63265397a613657e3aab"
    assert R.gid_of(sub).hex() == "3747c389aa1c3b32ca6f32a904ff7c18"


def test_gid_byte_order_by_a_second_route() -> None:
    """xxhash's canonical digest is the 128-bit value big-endian (high64 first); rmw_zenoh's
    GID is low64 then high64, each little-endian: the same 16 bytes reversed. The empty
    string's XXH3-128 is xxHash's published 99aa06d3014798d8 6001c324468d497f."""
    import xxhash

    assert R.gid_of("").hex() == "7f498d4624c30160d8984701d306aa99"
    assert xxhash.xxh3_128_hexdigest(b"") == "99aa06d3014798d86001c324468d497f"
    for token in [*CAPTURED_GIDS, "@ros2_lv/0/1f/0/1/MP/x", "x" * 300]:
        assert R.gid_of(token) == xxhash.xxh3_128_digest(token.encode())[::-1]


def test_gid_is_stable_unique_16_bytes() -> None:
    a, b = R.gid_of("@ros2_lv/0/1f/0/1/MP/x"), R.gid_of("@ros2_lv/0/1f/0/2/MP/x")
    assert len(a) == 16 and a != b and a == R.gid_of("@ros2_lv/0/1f/0/1/MP/x")


def test_transient_local_qos_string() -> None:
    """rmw enum TRANSIENT_LOCAL = 1 in the durability slot; volatile is the default, empty."""
    assert R.Qos("reliable", 1, "transient_local").keyexpr() == ":1:,1:,:,:,,"
    assert R.Qos("best_effort", 42, "transient_local").keyexpr() == "2:1:,:,:,:,,"
    assert R.Qos("reliable", 10).keyexpr() == "::,10:,:,:,,"
    with pytest.raises(UsageError, match="durability"):
        R.Qos(durability="forever")


def test_positional_attachment_bytes() -> None:
    gid = bytes(range(16))
    data = R.encode_attachment(R.Attachment(1, 1_700_000_000_123_456_789, gid))
    assert len(data) == 33
    assert data[:8] == struct.pack("<q", 1) and data[8:16] == struct.pack(
        "<q", 1_700_000_000_123_456_789)
    assert data[16] == 16 and data[17:] == gid
    assert R.decode_attachment(data) == (R.Attachment(1, 1_700_000_000_123_456_789, gid),
                                         R.POSITIONAL)


def test_labelled_attachment_bytes() -> None:
    gid = bytes(range(100, 116))
    data = R.encode_attachment(R.Attachment(5, 7, gid), R.LABELLED)
    assert data == (b"\x0fsequence_number" + struct.pack("<q", 5) + b"\x10source_timestamp"
                    + struct.pack("<q", 7) + b"\x0asource_gid\x10" + gid)
    assert R.decode_attachment(data) == (R.Attachment(5, 7, gid), R.LABELLED)


def test_attachments_equal_zenoh_ext_serialization() -> None:
    """zenoh-ext's serializer (what rmw_zenoh's zenoh-cpp uses) makes the same bytes."""
    from zenoh.ext import Int64, z_serialize

    gid = bytes(range(16))
    positional = z_serialize((Int64(3), Int64(99), gid)).to_bytes()
    labelled = z_serialize(("sequence_number", Int64(3), "source_timestamp", Int64(99),
                            "source_gid", gid)).to_bytes()
    assert R.encode_attachment(R.Attachment(3, 99, gid)) == positional
    assert R.encode_attachment(R.Attachment(3, 99, gid), R.LABELLED) == labelled


@pytest.mark.parametrize("bad", [b"", bytes(32), b"\x0fsequence_number" + bytes(8),
                                 b"\x03abc" + bytes(40)])
def test_bad_attachments_are_rejected(bad: bytes) -> None:
    with pytest.raises(CdrError) as info:
        R.decode_attachment(bad)
    assert info.value.reason == "bad_attachment"
