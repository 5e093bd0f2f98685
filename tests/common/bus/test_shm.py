"""Large payloads through Zenoh shared memory, and the same bytes where it cannot be used."""

from __future__ import annotations

import json
import os
import threading
import time

import pytest
import zenoh

from stereonav.common.bus import shm
from stereonav.common.bus.config import zenoh_config
from tests.support import free_port


def test_small_payloads_stay_bytes_and_large_ones_are_shared():
    payloads = shm.ShmPayloads(pool_bytes=4 * 1024 * 1024, threshold=1024)
    assert payloads.enabled
    assert payloads.wrap(b"x" * 100) == b"x" * 100
    big = os.urandom(300_000)
    wrapped = payloads.wrap(big)
    assert not isinstance(wrapped, bytes) and bytes(wrapped) == big
    assert (payloads.shared, payloads.plain) == (1, 0)


def test_a_full_pool_falls_back_to_plain_bytes():
    payloads = shm.ShmPayloads(pool_bytes=1024 * 1024, threshold=1024)
    held = [payloads.wrap(os.urandom(300_000)) for _ in range(3)]  # still referenced
    big = os.urandom(300_000)
    assert payloads.wrap(big) == big
    assert payloads.plain == 1 and payloads.shared == 3
    del held


def test_switched_off_by_the_environment(monkeypatch):
    monkeypatch.setenv(shm.ENV_SWITCH, "0")
    payloads = shm.ShmPayloads()
    big = os.urandom(200_000)
    assert not payloads.enabled and payloads.wrap(big) is big


@pytest.mark.slow
def test_through_a_router_shared_on_this_host_and_bytes_without_shared_memory():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router_conf = zenoh.Config()
    router_conf.insert_json5("mode", '"router"')
    router_conf.insert_json5("listen/endpoints", json.dumps([endpoint]))
    router_conf.insert_json5("scouting/multicast/enabled", "false")
    # a subscriber that cannot map our memory, as one on another machine
    plain_conf = zenoh_config("client", [endpoint])
    plain_conf.insert_json5("transport/shared_memory/enabled", "false")
    payloads = shm.ShmPayloads(pool_bytes=8 * 1024 * 1024)
    big = os.urandom(614_400)
    got: dict[str, tuple[bool, bytes]] = {}
    done = threading.Event()

    def on(name: str):
        def cb(sample: zenoh.Sample) -> None:
            got[name] = (sample.payload.as_shm() is not None, sample.payload.to_bytes())
            if len(got) == 2:
                done.set()
        return cb

    with zenoh.open(router_conf), \
            zenoh.open(zenoh_config("client", [endpoint])) as pub_s, \
            zenoh.open(zenoh_config("client", [endpoint])) as local_s, \
            zenoh.open(plain_conf) as plain_s:
        subs = [local_s.declare_subscriber("t/shm", on("local")),
                plain_s.declare_subscriber("t/shm", on("plain"))]
        pub = pub_s.declare_publisher("t/shm")
        deadline = time.monotonic() + 10
        while not done.is_set() and time.monotonic() < deadline:
            pub.put(payloads.wrap(big))
            done.wait(0.5)
        for sub in subs:
            sub.undeclare()
        pub.undeclare()
    assert done.is_set(), got.keys()
    assert got["local"] == (True, big)
    assert got["plain"] == (False, big)
