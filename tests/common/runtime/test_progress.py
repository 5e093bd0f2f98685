"""The progress line (common/runtime/progress.py): its format, throttling, the last item."""

from __future__ import annotations

import io

from stereonav.common.runtime.progress import ProgressBar, format_progress
from tests.support import FakeClock


def test_format_progress_with_and_without_a_total() -> None:
    assert format_progress(5, 10, 2.0, unit="fps", width=10) == \
        "[#####.....]     5/10  50%    2.0 fps    2.0 s"
    assert format_progress(1, 4, 0.0, width=4) == "[#...]     1/4  25%    0.0 /s    0.0 s"
    assert format_progress(30, None, 2.9, unit="msg/s") == \
        "   30 sent   10.0 msg/s    2.9 s"
    assert format_progress(12, 10, 1.0, width=4).startswith("[####]    12/10 100%")


def test_progress_bar_throttles_and_finishes_with_the_last_item() -> None:
    clock = FakeClock()
    buf = io.StringIO()
    bar = ProgressBar(4, buf, unit="fps", width=8, clock=clock)
    bar.update(1)                           # the clock starts here
    clock.t += 0.05
    bar.update(2)                           # too soon: not shown
    clock.t += 0.1
    bar.update(3, force=True)
    clock.t += 0.01
    bar.update(4)                           # the last item is always shown
    bar.finish(4)
    lines = buf.getvalue().split("\r")[1:]
    assert [line[:18] for line in lines] == ["[##......]     1/4", "[######..]     3/4",
                                             "[########]     4/4", "[########]     4/4"]
    assert "18.8 fps" in lines[-1] and lines[-1].endswith("0.2 s\n")    # 3 more in 0.16 s


def test_progress_bar_without_a_total_counts() -> None:
    clock = FakeClock()
    buf = io.StringIO()
    bar = ProgressBar(None, buf, unit="msg/s", clock=clock)
    for i in range(1, 11):
        clock.t += 0.125 if i > 1 else 0.0
        bar.update(i)
    bar.finish(10)
    text = buf.getvalue()
    assert text.count("\r") == 11          # each update 0.125 s apart, and the final one
    assert text.startswith("\r    1 sent    0.0 msg/s    0.0 s\r    2 sent")
    assert text.endswith("\r   10 sent    8.0 msg/s    1.1 s\n")
