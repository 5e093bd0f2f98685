"""The recorded pairs of an MCAP file as a frame source (``camera --source RUN.mcap``).

A :class:`~stereonav.common.media.sources.base.FrameSource` over the recording reader, like the
folder source is over image files: it reads as fast as the caller iterates. The camera
paces it by the recorded stamps (``Frame.recorded_stamp_ns``, see
:class:`~stereonav.common.logic.pacing.StampPacer`), as it paces every other source by
``--fps``.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Iterator
from typing import Any

import numpy as np

from stereonav.common.media.errors import RecordingError
from stereonav.common.media.recording import DEFAULT_MAX_CHUNK_BYTES, Recording
from stereonav.common.media.sources.base import FrameSource
from stereonav.common.wire import images, messages

log = logging.getLogger(__name__)

__all__ = ["McapSource"]


class McapSource(FrameSource):
    """The pairs of one robot in a recording, in recorded order.

    ``robot``: whose pairs (default: the only robot with pairs). ``start_s`` skips the first
    seconds of the recording (measured from its first message); ``start``/``count``/
    ``loop``/``size``/``calibration`` act as for every source, over the pairs after
    ``start_s``. ``Frame.index`` is the pair's position after ``start_s``. The length is
    known for a complete file only. A recorded pair that does not decode is skipped with a
    warning. RecordingError when the file cannot serve (no pairs, no such robot,
    ``start_s`` past its last pair).
    """

    kind = "mcap"

    def __init__(self, path: str | os.PathLike[str], *, robot: str | None = None,
                 start_s: float = 0.0, max_chunk_bytes: int = DEFAULT_MAX_CHUNK_BYTES,
                 **options: Any) -> None:
        if start_s < 0:
            raise RecordingError(f"--from must be >= 0 seconds, got {start_s:g}")
        self.recording = Recording(path, max_chunk_bytes=max_chunk_bytes)
        try:
            self.robot = self._choose_robot(robot)
            self.start_s = float(start_s)
            self._start_ns = self._origin_ns() + int(self.start_s * 1e9) if start_s else None
            skipped = self._count_skipped() if self._start_ns is not None else 0
            total = (self.recording.count("pair", self.robot) - skipped
                     if self.recording.complete else None)
            super().__init__(f"recording {self.recording.path}", total, **options)
        except BaseException:
            self.recording.close()
            raise

    def _choose_robot(self, robot: str | None) -> str:
        path = self.recording.path
        robots = sorted({c.robot for c in self.recording.channels if c.kind == "pair"})
        if not robots:
            raise RecordingError(f"{path} holds no recorded pairs")
        if robot in (None, "*"):
            if len(robots) > 1:
                raise RecordingError(f"{path} holds pairs of several robots {robots}: "
                                     "choose one")
            return robots[0]
        if robot not in robots:
            raise RecordingError(f"{path} holds no pairs of robot {robot!r} (has {robots})")
        return robot

    def _origin_ns(self) -> int:
        """Log time of the first recorded message (the summary's start, if there is one)."""
        origin = self.recording.start_ns
        if origin is None:
            first = next(self.recording.messages(), None)
            origin = 0 if first is None else first.log_time_ns
        return origin

    def _count_skipped(self) -> int:
        """Pairs logged before ``start_s``; RecordingError when that is all of them."""
        assert self._start_ns is not None
        skipped = seen = 0
        first = last = None
        for m in self.recording.messages(["pair"], robot=self.robot):
            seen += 1
            skipped += m.log_time_ns < self._start_ns
            first = m.log_time_ns if first is None else min(first, m.log_time_ns)
            last = m.log_time_ns if last is None else max(last, m.log_time_ns)
        if seen and skipped == seen and first is not None and last is not None:
            origin = self._start_ns - int(self.start_s * 1e9)
            raise RecordingError(
                f"{self.recording.path}: no pairs at or after {self.start_s:g} s (its pairs "
                f"span {(first - origin) / 1e9:.1f}-{(last - origin) / 1e9:.1f} s)")
        return skipped

    def _pairs(self, start: int) -> Iterator[tuple[np.ndarray, np.ndarray, int, int | None]]:
        index = 0
        for rec in self.recording.messages(["pair"], robot=self.robot,
                                           start_ns=self._start_ns):
            if index < start:
                index += 1
                continue
            try:
                pair = rec.decode()
                left, right = images.pair_images(pair)
            except messages.MessageError as exc:
                log.warning("skipping recorded pair: %s", exc)
                continue
            if pair.camera is not None:
                self.camera = pair.camera
            yield left, right, index, pair.stamp_ns
            index += 1

    def _release(self) -> None:
        self.recording.close()
