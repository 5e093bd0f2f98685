"""Large payloads through Zenoh shared memory when publisher and subscriber share a host.

A pair (614 kB at 640 x 480) or a disparity map put as plain bytes is copied into Zenoh's
transport, cut into 64 kB fragments and reassembled at the router and again at the
subscriber. Put from a shared-memory buffer, only a small reference crosses the links to
processes on the same host (the router included); the subscriber maps the same memory.
Zenoh decides per link: to a process on another machine, or one whose config has
``transport/shared_memory/enabled: false``, the same put is sent as ordinary bytes, so
the messages and keys are the same everywhere and nothing changes across machines.

The Python API cannot write into a shared buffer in place, so the payload is copied in
once (measured: cheaper than the transport's fragmenting by far). When the pool is full
(subscribers still hold buffers) or the Zenoh build has no shared memory, the payload is
published as plain bytes: never blocked, never lost.
"""

from __future__ import annotations

import logging
import os
from typing import Any

import zenoh

log = logging.getLogger(__name__)

#: payloads from this size on go through shared memory (smaller ones: plain bytes)
SHM_THRESHOLD = 64 * 1024
#: default pool: about 13 pairs of 640 x 480 in flight (its pages count as resident once
#: used, so it is kept small: a full pool only means plain bytes for a while)
SHM_POOL_BYTES = 8 * 1024 * 1024
#: set to 0 to publish everything as plain bytes
ENV_SWITCH = "STEREONAV_SHM"


class ShmPayloads:
    """``wrap(payload)``: a shared-memory copy of a large payload, else the payload."""

    def __init__(self, pool_bytes: int = SHM_POOL_BYTES,
                 threshold: int = SHM_THRESHOLD) -> None:
        self.threshold = threshold
        self.shared = 0     # payloads put through shared memory
        self.plain = 0      # large payloads put as bytes (pool full, no shared memory)
        self._provider: Any = None
        self._policy: Any = None
        if os.environ.get(ENV_SWITCH, "1") == "0":
            return
        try:
            from zenoh import shm
        except ImportError:  # a zenoh build without shared memory
            return
        try:
            self._provider = shm.ShmProvider.default_backend(pool_bytes)
            self._policy = shm.GarbageCollect()
        except zenoh.ZError as exc:  # e.g. /dev/shm too small or missing
            log.info("Zenoh shared memory unavailable (%s): publishing plain bytes", exc)
            self._provider = None

    @property
    def enabled(self) -> bool:
        return self._provider is not None

    def wrap(self, payload: bytes) -> Any:
        """What to put: ``payload`` itself, or a shared-memory buffer holding it."""
        n = len(payload)
        if self._provider is None or n < self.threshold:
            return payload
        try:
            buf = self._provider.alloc(n, self._policy)
            buf[0:n] = payload
        except zenoh.ZError:  # the pool is full: subscribers still hold its buffers
            self.plain += 1
            return payload
        self.shared += 1
        return buf
