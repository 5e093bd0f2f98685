"""The launcher (common/runtime/launch.py): pipeline files read with bounds into command
lines, readiness through a watcher, supervision and teardown order with real children."""

from __future__ import annotations

import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import ClassVar

import pytest

from stereonav.common.runtime.children import Child
from stereonav.common.runtime.errors import LaunchError, PipelineError
from stereonav.common.runtime.launch import (
    MAX_FILE_BYTES,
    Launch,
    Pipeline,
    Router,
    Service,
    connect_endpoints,
    load_pipeline,
    parse_pipeline,
)

GOOD = """
[pipeline]
robot = "r1"
config = "zenoh/robot.json5"

[router]
listen = ["tcp/0.0.0.0:7447"]

[services.disparity]
flags = { max-disparity = 64, no-wait = true, quiet = false }

[services.camera]
after = ["disparity"]
robot = "r2"
flags = { source = "sample", fps = 7.5, encoding = ["png"] }
args = ["--count", "3"]
"""


def test_a_file_becomes_command_lines_in_file_order(tmp_path: Path) -> None:
    p = parse_pipeline(GOOD, "good.toml", base=tmp_path)
    assert [s.name for s in p.services] == ["disparity", "camera"]
    assert p.router == Router(listen=("tcp/0.0.0.0:7447",))
    connect = connect_endpoints(p.router.listen)
    assert connect == ["tcp/127.0.0.1:7447"]
    config = str(tmp_path / "zenoh" / "robot.json5")
    assert p.argv(p.services[0], connect) == [
        "disparity", "--robot", "r1", "--connect", "tcp/127.0.0.1:7447", "--config", config,
        "--max-disparity", "64", "--no-wait"]
    assert p.argv(p.services[1], connect) == [
        "camera", "--robot", "r2", "--connect", "tcp/127.0.0.1:7447", "--config", config,
        "--source", "sample", "--fps", "7.5", "--encoding", "png", "--count", "3"]
    assert [s.ready for s in p.services] == ["alive", "alive"]
    assert p.services[1].after == ("disparity",) and p.ready_timeout_s == 120.0


@pytest.mark.parametrize(("text", "words"), [
    ("[services.camera]\nflgs = {}\n", "good.toml: services.camera.flgs: unknown key"),
    ("[pipeline]\nrobot = 3\n[services.a]\n", "pipeline.robot: must be a non-empty string"),
    ("[services.a]\nafter = ['b']\n[services.b]\n", "services.a.after: 'b' is not a service "
                                                    "above this one"),
    ("[services.a]\nflags = { Fps = 3 }\n", "services.a.flags.Fps: a flag is written"),
    ("[services.a]\nflags = { robot = 'x' }\n", "services.a.flags.robot: give robot as a key"),
    ("[services.a]\nflags = { fps = {} }\n", "services.a.flags.fps: must be a string"),
    ("[services.a]\nready = 'soon'\n", "services.a.ready: must be one of alive, started"),
    ("[services.a]\non_exit = 'x'\n", "services.a.on_exit: must be one of stop, ignore"),
    ("[pipeline]\nready_timeout_s = -1\n[services.a]\n", "pipeline.ready_timeout_s: must be"),
    ("[pipeline]\nrobot = 'r'\n", "services: a pipeline needs at least one service"),
    ("[services.router]\n", "services.router: the router is the [router] table"),
    ("[services.'9x']\n", "services.9x: must be a name"),
    ("[services.a]\nenv = { 'A-B' = 'x' }\n", "services.a.env.A-B: must be NAME"),
    ("[services.a]\nargs = 'x'\nconnect = [1]\n", "services.a.connect: must be a list"),
    ("[servics.a]\n", "good.toml: servics: unknown key"),
    ("[services.a\n", "good.toml: not valid TOML"),
])
def test_a_bad_file_is_one_line_naming_the_key(text: str, words: str) -> None:
    with pytest.raises(PipelineError) as err:
        parse_pipeline(text, "good.toml")
    assert words in str(err.value) and "\n" not in str(err.value)


def test_files_are_read_with_bounds(tmp_path: Path) -> None:
    big = tmp_path / "big.toml"
    big.write_text("# " + "x" * MAX_FILE_BYTES + "\n[services.a]\n")
    with pytest.raises(PipelineError, match="at most 64 KiB"):
        load_pipeline(big)
    many = "".join(f"[services.s{i}]\n" for i in range(40))
    with pytest.raises(PipelineError, match="at most 32 services"):
        parse_pipeline(many)
    with pytest.raises(PipelineError, match="no pipeline file"):
        load_pipeline(tmp_path / "none.toml")
    (tmp_path / "bin.toml").write_bytes(b"\xff\xfe[services.a]")
    with pytest.raises(PipelineError, match="not UTF-8"):
        load_pipeline(tmp_path / "bin.toml")


class FakeWatcher:
    """Alive after ``after`` calls; records what it was asked."""

    def __init__(self, after: int) -> None:
        self.calls: list[list[tuple[str, str]]] = []
        self.after = after
        self.closed = False

    def missing(self, wanted: Sequence[tuple[str, str]], timeout: float,
                stop: threading.Event) -> set[tuple[str, str]]:
        self.calls.append(list(wanted))
        time.sleep(min(timeout, 0.05))
        return set(wanted) if len(self.calls) < self.after else set()

    def close(self) -> None:
        self.closed = True


class Recorded(Child):
    """A child that notes when it is stopped."""

    order: ClassVar[list[str]] = []

    def stop(self, timeout: float = 3.0) -> int:
        Recorded.order.append(self.name)
        return super().stop(timeout)


def _sleeper(name: str, **kw: object) -> Service:
    # `sim-world --help` would exit at once; `echo` with no router stays up, quietly waiting
    return Service(name, command="echo", args=("--timeout", "60"), **kw)  # type: ignore[arg-type]


@pytest.mark.slow
def test_start_wait_supervise_and_teardown_in_reverse_order(tmp_path: Path) -> None:
    pipeline = Pipeline(services=(_sleeper("first", ready="alive"),
                                  _sleeper("second", after=("first",), on_exit="ignore"),
                                  _sleeper("third", after=("second",))),
                        router=Router(listen=("tcp/127.0.0.1:0",)), robot="r9",
                        stop_grace_s=3)
    watcher = FakeWatcher(after=3)
    Recorded.order = []
    with Launch(pipeline, watch=lambda endpoints: watcher, log_dir=tmp_path,
                child_type=Recorded) as launch:
        assert launch.endpoints[0].startswith("tcp/127.0.0.1:") and \
            not launch.endpoints[0].endswith(":0")
        launch.start()
        assert watcher.calls == [[("r9", "echo")]] * 3      # only "first" waits for a token
        assert all(launch.child(n).alive() for n in ("router", "first", "second", "third"))
        assert launch.child("first").argv[3:] == [
            "echo", "--robot", "r9", "--connect", launch.endpoints[0], "--timeout", "60"]
        launch.child("second").terminate()                  # on_exit = "ignore"
        launch.child("second").wait(10)
        launch.child("third").terminate()                   # on_exit = "stop": ends it
        code = launch.supervise()
        # 0 when it ended well (its SIGTERM handler was in place), 1 when it died by it
        assert code == (0 if launch.child("third").popen.returncode == 0 else 1)
    assert Recorded.order == ["third", "second", "first", "router"]
    assert watcher.closed
    assert not any(launch.child(n).alive() for n in ("router", "first", "second", "third"))


@pytest.mark.slow
def test_a_restarted_service_is_a_new_process_with_the_same_command(tmp_path: Path) -> None:
    pipeline = Pipeline(services=(_sleeper("first"), _sleeper("second", ready="alive")),
                        router=Router(listen=("tcp/127.0.0.1:0",)), robot="r9",
                        stop_grace_s=3)
    with Launch(pipeline, watch=lambda endpoints: FakeWatcher(after=1),
                log_dir=tmp_path) as launch:
        launch.start()
        old, first, router = launch.child("second"), launch.child("first"), launch.child("router")
        launch.restart("second")
        new = launch.child("second")
        assert new.pid != old.pid and not old.alive() and new.alive()
        assert new.argv == old.argv
        assert launch.child("first") is first and first.alive() and router.alive()
        with pytest.raises(KeyError):
            launch.restart("third")
    assert not new.alive()


@pytest.mark.slow
def test_a_service_that_exits_before_it_is_ready_is_a_launch_error(tmp_path: Path) -> None:
    bad = Service("decide", args=("--stale-ms", "-5"))       # exit 2: bad flag
    pipeline = Pipeline(services=(bad,), router=Router(listen=("tcp/127.0.0.1:0",)))
    with Launch(pipeline, watch=lambda endpoints: FakeWatcher(after=10**6),
                log_dir=tmp_path) as launch, \
            pytest.raises(LaunchError, match="decide exited with code 2 before it was ready"):
        launch.start()


def test_a_busy_router_port_is_refused_before_anything_starts() -> None:
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        sock.listen()
        port = sock.getsockname()[1]
        pipeline = Pipeline(services=(Service("decide"),),
                            router=Router(listen=(f"tcp/127.0.0.1:{port}",)))
        with pytest.raises(LaunchError, match=f"port {port} is in use"):
            Launch(pipeline)


def test_without_a_watcher_alive_services_time_out_as_not_alive() -> None:
    class Never(FakeWatcher):
        def missing(self, wanted, timeout, stop):  # type: ignore[no-untyped-def]
            time.sleep(0.01)
            return set(wanted)

    launch = Launch(Pipeline(services=(Service("decide"),)), watch=lambda e: Never(0))
    fake = type("C", (), {"popen": type("P", (), {"poll": lambda self: None})()})()
    from stereonav.common.runtime.launch import _Started

    launch.started.append(_Started(launch.pipeline.services[0], fake))  # type: ignore[arg-type]
    with pytest.raises(LaunchError, match=r"not alive after 0\.2 s: decide"):
        launch.wait_ready(["decide"], timeout=0.2)
