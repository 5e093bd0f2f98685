"""The generic entities the ROS 2 area builds on (common/bus/entities.py): a publisher with
attachments, a subscriber handed key and bytes, a liveliness token, the session id."""

from __future__ import annotations

import threading
import time

import pytest

from stereonav.common.bus.entities import (
    Publisher,
    declare_subscriber,
    declare_token,
    session_id,
)
from stereonav.common.bus.session import undeclare_all


@pytest.mark.slow
def test_publisher_subscriber_token_and_id(two_peers):
    sa, sb = two_peers
    got: list[tuple[str, bytes]] = []
    attachments: list[bytes | None] = []
    arrived = threading.Event()

    def on_sample(key: str, payload: bytes) -> None:
        got.append((key, payload))
        if len(got) == 2:
            arrived.set()

    sub = declare_subscriber(sb, "t/entities/*", on_sample)
    raw = sb.declare_subscriber(
        "t/entities/*", lambda s: attachments.append(
            None if s.attachment is None else s.attachment.to_bytes()))
    pub = Publisher(sa, "t/entities/a", reliable=True, drop=False)
    token = declare_token(sa, "t/alive/entities")
    try:
        time.sleep(0.3)
        pub.put(b"one")
        pub.put(b"two", attachment=b"\x01\x02")
        assert arrived.wait(3)
        assert got == [("t/entities/a", b"one"), ("t/entities/a", b"two")]
        deadline = time.monotonic() + 3
        while len(attachments) < 2 and time.monotonic() < deadline:
            time.sleep(0.02)
        assert attachments == [None, b"\x01\x02"]
        alive = [str(r.ok.key_expr) for r in sb.liveliness().get("t/alive/**", timeout=2)
                 if r.ok is not None]
        assert alive == ["t/alive/entities"]
        assert session_id(sa) == str(sa.info.zid()) and session_id(sa) != session_id(sb)
    finally:
        undeclare_all(token, pub, raw, sub)
