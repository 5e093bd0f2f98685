"""What a ROS 2 node using rmw_zenoh expects on Zenoh: key expressions, liveliness tokens,
QoS strings, publisher GIDs and the attachment of every sample. Strings and bytes only.

The reference is rmw_zenoh's design document (github.com/ros2/rmw_zenoh, ``docs/design.md``,
sections "Topic and Service name mapping to Zenoh key expressions", "Graph Cache" and
"Publishers") and its sources (``liveliness_utils.cpp`` for the token and QoS strings,
``attachment_helpers.cpp`` for the attachment):

- data key: ``<domain_id>/<fully_qualified_name>/<type_name>/<type_hash>``, the name without
  its leading ``/``, e.g. ``0/chatter/std_msgs::msg::dds_::String_/RIHS01_df66...``;
- node token: ``@ros2_lv/<domain_id>/<session_id>/<node_id>/<node_id>/NN/<mangled_enclave>/
  <mangled_namespace>/<node_name>``;
- publisher token: ``@ros2_lv/<domain_id>/<session_id>/<node_id>/<entity_id>/MP/
  <mangled_enclave>/<mangled_namespace>/<node_name>/<mangled_qualified_name>/<type_name>/
  <type_hash>/<qos>``, where mangling replaces every ``/`` by ``%`` (an empty enclave or
  namespace is ``%``);
- attachment (rmw_zenoh's current, *positional* format): int64 sequence number (from 1),
  int64 source timestamp (ns since the Unix epoch), both little-endian, then the 16-byte
  GID with its length as one byte (16). Earlier releases wrote a *labelled* form, each
  value after its name: ``"sequence_number"``, ``"source_timestamp"``, ``"source_gid"``
  (zenoh-ext serialization: strings and byte arrays after a LEB128 length).

GID (``liveliness_utils.cpp``, ``Entity`` constructor): rmw_zenoh hashes the entity's whole
liveliness token with XXH3-128 (``simplified_xxhash3.cpp``: the portable XXH3 of xxHash,
default secret, seed 0) and stores ``low64`` then ``high64``, each with ``memcpy`` from a
little-endian host: ``gid = low64.to_bytes(8, "little") + high64.to_bytes(8, "little")``.
A ROS 2 node computes the same 16 bytes from the token it sees in the graph and compares
them with the GID in each sample's attachment (message info, lost-message counting,
``ros2 topic info -v``), so they must be exact; the ``xxhash`` package computes XXH3-128.
"""

from __future__ import annotations

import re
import struct
from dataclasses import dataclass

from stereonav.common.errors import import_extra
from stereonav.common.ros2.errors import CdrError, Ros2UsageError

ADMIN_SPACE = "@ros2_lv"
NODE, PUBLISHER, SUBSCRIPTION = "NN", "MP", "MS"
GID_SIZE = 16
MAX_DOMAIN_ID = 232                  # ROS 2's largest ROS_DOMAIN_ID
POSITIONAL, LABELLED = "positional", "labelled"
ATTACHMENT_FORMATS = (POSITIONAL, LABELLED)

# rmw QoS enum values (rmw/types.h) and rmw_zenoh's defaults (qos.cpp): a value equal to the
# default is left out of the token's QoS string.
RELIABLE, BEST_EFFORT = 1, 2
TRANSIENT_LOCAL, VOLATILE = 1, 2
KEEP_LAST, KEEP_ALL = 1, 2
DEFAULT_DEPTH = 42
RELIABILITIES = {"reliable": RELIABLE, "best_effort": BEST_EFFORT}
DURABILITIES = {"volatile": VOLATILE, "transient_local": TRANSIENT_LOCAL}

_TOKEN = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_NODE = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,254}")


# --------------------------------------------------------------------------- names

def _check_tokens(name: str, what: str) -> list[str]:
    parts = name.strip("/").split("/") if name.strip("/") else []
    for part in parts:
        if not _TOKEN.fullmatch(part) or "__" in part:
            raise Ros2UsageError(
                f"bad ROS 2 {what} {name!r}: each part between '/' needs letters, digits and "
                "single underscores, not starting with a digit")
    if "//" in name or (len(name) > 1 and name.endswith("/")):
        raise Ros2UsageError(f"bad ROS 2 {what} {name!r}: no empty parts, no trailing '/'")
    return parts


def namespace(ns: str) -> str:
    """A node namespace as ROS writes it: ``""``/``"/"`` -> ``"/"``, ``"robot1"`` ->
    ``"/robot1"``."""
    parts = _check_tokens(ns or "/", "namespace")
    return "/" + "/".join(parts)


def node_name(name: str) -> str:
    if not _NODE.fullmatch(name or ""):
        raise Ros2UsageError(f"bad ROS 2 node name {name!r}: letters, digits and _, not "
                             "starting with a digit, at most 255 characters")
    return name


def qualified_topic(topic: str, ns: str = "/") -> str:
    """The fully qualified topic name: absolute names stay, relative ones go under the
    namespace (``cmd_vel`` in ``/robot1`` -> ``/robot1/cmd_vel``)."""
    parts = _check_tokens(topic, "topic name")
    if not parts:
        raise Ros2UsageError(f"bad ROS 2 topic name {topic!r}: empty")
    if topic.startswith("/"):
        return "/" + "/".join(parts)
    base = namespace(ns)
    return (base.rstrip("/") + "/" + "/".join(parts)) if base != "/" else "/" + "/".join(parts)


def domain_id(domain: int) -> int:
    if isinstance(domain, bool) or not isinstance(domain, int) \
            or not 0 <= domain <= MAX_DOMAIN_ID:
        raise Ros2UsageError(f"bad ROS_DOMAIN_ID {domain!r}: use 0 to {MAX_DOMAIN_ID}")
    return domain


def mangle(name: str) -> str:
    """rmw_zenoh's ``mangle_name``: every ``/`` becomes ``%`` (empty -> ``%``)."""
    return name.replace("/", "%") if name else "%"


def data_key(domain: int, topic: str, type_name: str, type_hash: str) -> str:
    """``<domain>/<topic without leading '/'>/<dds type name>/<type hash>``."""
    return f"{domain_id(domain)}/{qualified_topic(topic).strip('/')}/{type_name}/{type_hash}"


def data_key_any_hash(domain: int, topic: str, type_name: str) -> str:
    """The data key with ``*`` for the type hash (subscribers: a Humble publisher says
    ``TypeHashNotSupported``, newer ones an ``RIHS01_`` hash)."""
    return f"{domain_id(domain)}/{qualified_topic(topic).strip('/')}/{type_name}/*"


def bridge_key(topic: str, ns: str = "/") -> str:
    """The key zenoh-bridge-ros2dds routes a ROS 2 topic to: the qualified name without
    its leading ``/`` (``/robot1/cmd_vel`` -> ``robot1/cmd_vel``)."""
    return qualified_topic(topic, ns).strip("/")


# --------------------------------------------------------------------------- QoS, tokens

@dataclass(frozen=True)
class Qos:
    """The QoS an entity announces: reliability, durability (``transient_local`` for latched
    topics such as ``/tf_static``), KEEP_LAST ``depth``; no deadline, lifespan or lease."""

    reliability: str = "reliable"
    depth: int = 10
    durability: str = "volatile"

    def __post_init__(self) -> None:
        if self.reliability not in RELIABILITIES:
            raise Ros2UsageError(f"bad QoS reliability {self.reliability!r}: use "
                                 f"{' or '.join(RELIABILITIES)}")
        if isinstance(self.depth, bool) or not isinstance(self.depth, int) \
                or not 1 <= self.depth <= 10_000:
            raise Ros2UsageError(f"bad QoS depth {self.depth!r}: use 1 to 10000")
        if self.durability not in DURABILITIES:
            raise Ros2UsageError(f"bad QoS durability {self.durability!r}: use "
                                 f"{' or '.join(DURABILITIES)}")

    @property
    def transient_local(self) -> bool:
        return self.durability == "transient_local"

    def keyexpr(self) -> str:
        """rmw_zenoh's ``qos_to_keyexpr``: ``<rel>:<dur>:<hist>,<depth>:<deadline s>,<ns>:
        <lifespan s>,<ns>:<liveliness>,<lease s>,<ns>`` with defaults left empty, e.g.
        ``::,10:,:,:,,`` for reliable volatile depth 10, ``:1:,1:,:,:,,`` for reliable
        transient-local depth 1 (``/tf_static``)."""
        rel = RELIABILITIES[self.reliability]
        rel_s = "" if rel == RELIABLE else str(rel)
        dur = DURABILITIES[self.durability]
        dur_s = "" if dur == VOLATILE else str(dur)
        depth_s = "" if self.depth == DEFAULT_DEPTH else str(self.depth)
        return f"{rel_s}:{dur_s}:,{depth_s}:,:,:,,"


@dataclass(frozen=True)
class Node:
    """A ROS 2 node as rmw_zenoh announces it: domain, Zenoh session id, namespace, name."""

    domain: int
    zid: str
    name: str
    namespace: str = "/"
    node_id: int = 0
    enclave: str = ""

    def __post_init__(self) -> None:
        domain_id(self.domain)
        node_name(self.name)
        object.__setattr__(self, "namespace", namespace(self.namespace))
        if not re.fullmatch(r"[0-9a-f]{1,32}", self.zid or ""):
            raise Ros2UsageError(f"bad Zenoh session id {self.zid!r}: hex digits")

    def _prefix(self, entity_id: int, kind: str) -> str:
        return (f"{ADMIN_SPACE}/{self.domain}/{self.zid}/{self.node_id}/{entity_id}/{kind}/"
                f"{mangle(self.enclave)}/{mangle(self.namespace.rstrip('/'))}/{self.name}")

    def token(self) -> str:
        """The node's liveliness token (kind ``NN``)."""
        return self._prefix(self.node_id, NODE)

    def topic(self, topic: str) -> str:
        """A topic name of this node, qualified by its namespace."""
        return qualified_topic(topic, self.namespace)


def entity_token(node: Node, entity_id: int, kind: str, topic: str, type_name: str,
                 type_hash: str, qos: Qos) -> str:
    """The liveliness token of a publisher (``MP``) or subscription (``MS``) of ``node``."""
    if kind not in (PUBLISHER, SUBSCRIPTION):
        raise ValueError(f"entity kind must be {PUBLISHER} or {SUBSCRIPTION}, got {kind!r}")
    if entity_id == node.node_id:
        raise ValueError(f"entity id {entity_id} is the node's own id")
    return (f"{node._prefix(entity_id, kind)}/{mangle(node.topic(topic))}/{type_name}/"
            f"{type_hash}/{qos.keyexpr()}")


def gid_of(token: str) -> bytes:
    """The 16-byte GID rmw_zenoh gives the entity with this liveliness token: XXH3-128 of
    the token's bytes, ``low64`` then ``high64``, each little-endian (the ros2 extra's
    xxhash; MissingExtraError without it)."""
    xxhash = import_extra("xxhash", "ros2", "rmw_zenoh identities (GIDs)")
    value = xxhash.xxh3_128_intdigest(token.encode())
    low, high = value & 0xFFFF_FFFF_FFFF_FFFF, value >> 64
    return low.to_bytes(8, "little") + high.to_bytes(8, "little")


# --------------------------------------------------------------------------- attachment

@dataclass(frozen=True)
class Attachment:
    sequence_number: int
    source_timestamp_ns: int
    gid: bytes


_LABELS = (b"sequence_number", b"source_timestamp", b"source_gid")


def _int64(value: int, name: str) -> bytes:
    if isinstance(value, bool) or not isinstance(value, int) \
            or not -(2**63) <= value < 2**63:
        raise ValueError(f"{name} must be an int64, got {value!r}")
    return struct.pack("<q", value)


def encode_attachment(att: Attachment, fmt: str = POSITIONAL) -> bytes:
    """The attachment bytes rmw_zenoh reads, in the ``positional`` (33 bytes) or
    ``labelled`` (77 bytes) format."""
    if len(att.gid) != GID_SIZE:
        raise ValueError(f"a GID has {GID_SIZE} bytes, got {len(att.gid)}")
    seq = _int64(att.sequence_number, "sequence_number")
    stamp = _int64(att.source_timestamp_ns, "source_timestamp")
    gid = bytes([GID_SIZE]) + bytes(att.gid)
    if fmt == POSITIONAL:
        return seq + stamp + gid
    if fmt == LABELLED:
        a, b, c = (bytes([len(label)]) + label for label in _LABELS)
        return a + seq + b + stamp + c + gid
    raise ValueError(f"attachment format must be one of {', '.join(ATTACHMENT_FORMATS)}, "
                     f"got {fmt!r}")


def decode_attachment(data: bytes) -> tuple[Attachment, str]:
    """(attachment, format) from either format; CdrError ``bad_attachment`` otherwise."""
    buf = bytes(data)
    if len(buf) == 33 and buf[16] == GID_SIZE:
        seq, stamp = struct.unpack_from("<qq", buf)
        return Attachment(seq, stamp, buf[17:]), POSITIONAL
    pos, values = 0, []
    try:
        for label, size in zip(_LABELS, (8, 8, 1 + GID_SIZE), strict=True):
            if buf[pos] != len(label) or buf[pos + 1:pos + 1 + len(label)] != label:
                raise CdrError("bad_attachment", f"expected label {label.decode()!r} at "
                                                 f"byte {pos}")
            pos += 1 + len(label)
            values.append(buf[pos:pos + size])
            pos += size
    except IndexError:
        raise CdrError("bad_attachment", f"attachment of {len(buf)} bytes is truncated"
                       ) from None
    if pos != len(buf) or len(values[2]) != 1 + GID_SIZE or values[2][0] != GID_SIZE:
        raise CdrError("bad_attachment", f"attachment of {len(buf)} bytes is in neither "
                                         "rmw_zenoh format")
    (seq,), (stamp,) = struct.unpack("<q", values[0]), struct.unpack("<q", values[1])
    return Attachment(seq, stamp, values[2][1:]), LABELLED
