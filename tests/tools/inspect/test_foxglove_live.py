"""``stereonav foxglove``: the bridge from bus payloads to Foxglove channels, and the live
server spoken to by a WebSocket client of Foxglove's protocol (foxglove.websocket.v1)."""

from __future__ import annotations

import json
import struct
import threading
import time
from pathlib import Path
from typing import Any

import cv2
import foxglove
import numpy as np
import pytest
from mcap.reader import make_reader

from stereonav.common.runtime.children import free_port
from stereonav.common.wire import images, keys, messages
from stereonav.tools.inspect import foxglove_live
from tests.support.foxglove import decode_compressed_image

STAMP = 1_700_000_000_000_000_000
SUBPROTOCOLS = ("foxglove.sdk.v1", "foxglove.websocket.v1")


def _direction(seq: int) -> messages.Direction:
    return messages.Direction(robot="r1", seq=seq, stamp_ns=STAMP + seq, angle_deg=-10.0 + seq,
                              backward=0.5, action="left", left_pct=1.0, center_pct=70.0,
                              right_pct=40.0, latency_ms=12.0)


def test_bridge_logs_what_a_sink_listens_to_and_rejects_bad_payloads(tmp_path: Path) -> None:
    context = foxglove.Context()
    bridge = foxglove_live.Bridge(context)
    key = keys.direction_key("r1")
    bridge.slots.put(key, messages.encode(_direction(0)))
    assert bridge.pump(0.1) is True and bridge.sent == {}     # no sink yet: not converted
    path = tmp_path / "live.mcap"
    with foxglove.open_mcap(path, context=context):
        left = np.tile(np.arange(64, dtype=np.uint8), (48, 1))
        bridge.slots.put(keys.pair_key("r1"), messages.encode(images.pair_from_images(
            left, left, robot="r1", seq=1, stamp_ns=STAMP + 1)))
        bridge.pump(0.1)
        for seq in (1, 2):
            bridge.slots.put(key, messages.encode(_direction(seq)))
            bridge.pump(0.1)
        bridge.slots.put(key, b"\xc1 not msgpack")
        bridge.pump(0.1)
        bridge.slots.put(keys.cmd_vel_key("r1"), messages.encode(messages.CmdVel(
            robot="r1", seq=0, stamp_ns=STAMP, linear_x_mps=0.2, angular_z_radps=0.1)))
        bridge.pump(0.1)
        assert bridge.pump(0.01) is False                      # nothing waiting
    assert bridge.rejected == {"not_msgpack": 1}
    assert bridge.sent == {"foxglove/r1/direction": 2, "foxglove/r1/left": 1,
                           "foxglove/r1/cmd_vel": 1}
    with open(path, "rb") as f:
        got = [(c.topic, s.name, c.message_encoding, m.log_time, m.data)
               for s, c, m in make_reader(f).iter_messages()]
    directions = [json.loads(d) for t, _, _, _, d in got if t.endswith("/direction")]
    assert [d["angle_deg"] for d in directions] == [-9.0, -8.0]
    (_, name, enc, log_time, data), = [g for g in got if g[0] == "foxglove/r1/left"]
    assert (name, enc, log_time) == ("foxglove.CompressedImage", "protobuf", STAMP + 1)
    image = cv2.imdecode(np.frombuffer(decode_compressed_image(data)["data"], np.uint8),
                         cv2.IMREAD_GRAYSCALE)
    assert image.shape == (48, 64) and np.abs(image.astype(int) - left).max() < 12


@pytest.mark.parametrize("argv, words", [
    (["--serve", "8765"], "HOST:PORT"),
    (["--serve", "127.0.0.1:http"], "bad port"),
    (["--serve", "127.0.0.1:70000"], "out of range"),
    (["--robot", "a/b"], "bad robot id"),
    (["--jpeg-quality", "101"], "0..100"),
])
def test_bad_input_is_exit_2(argv: list[str], words: str,
                             capsys: pytest.CaptureFixture[str]) -> None:
    assert foxglove_live.main(argv) == 2
    assert words in capsys.readouterr().err


class FoxgloveClient:
    """A WebSocket client of Foxglove's protocol (foxglove.sdk.v1 / .websocket.v1): subscribes
    to every advertised channel and counts the binary message-data frames (opcode 1, u32
    subscription, u64 log time)."""

    def __init__(self, url: str) -> None:
        from websockets.sync.client import ClientConnection, connect

        # foxglove-sdk 0.30 speaks foxglove.sdk.v1, the successor of foxglove.websocket.v1
        # with the same framing; the Foxglove app offers both
        self._conn = connect(url, subprotocols=[*SUBPROTOCOLS], open_timeout=10)
        self.ws: ClientConnection = self._conn.__enter__()
        self.channels: dict[int, dict[str, Any]] = {}
        self.by_sub: dict[int, str] = {}
        self.got: dict[str, list[tuple[float, int, bytes]]] = {}
        self.server_info: dict[str, Any] | None = None
        self._lock = threading.Lock()
        self._stop = False
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        from websockets.exceptions import ConnectionClosed

        try:
            while not self._stop:
                try:
                    frame = self.ws.recv(timeout=0.2)
                except TimeoutError:
                    continue
                if isinstance(frame, str):
                    self._control(json.loads(frame))
                elif frame[0] == 1:
                    sub, log_time = struct.unpack_from("<IQ", frame, 1)
                    with self._lock:
                        topic = self.by_sub[sub]
                        self.got.setdefault(topic, []).append(
                            (time.monotonic(), log_time, bytes(frame[13:])))
        except ConnectionClosed:
            return

    def _control(self, msg: dict[str, Any]) -> None:
        if msg["op"] == "serverInfo":
            self.server_info = msg
        elif msg["op"] == "advertise":
            subs = []
            with self._lock:
                for ch in msg["channels"]:
                    self.channels[ch["id"]] = ch
                    sub_id = len(self.by_sub) + 1
                    self.by_sub[sub_id] = ch["topic"]
                    subs.append({"id": sub_id, "channelId": ch["id"]})
            self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    def messages(self, topic: str) -> list[tuple[float, int, bytes]]:
        with self._lock:
            return list(self.got.get(topic, []))

    def close(self) -> None:
        self._stop = True
        self._conn.__exit__(None, None, None)
        self._thread.join(5)


@pytest.mark.slow
def test_live_channels_arrive_at_the_frame_rate(cluster: Any) -> None:
    fps = 10.0
    port = free_port()
    cluster.start_router()
    fox = cluster.start("foxglove", "--serve", f"127.0.0.1:{port}", "--robot", "robot")
    cluster.start_service("disparity", "--max-disparity", "64")
    cluster.start_service("decide")
    deadline = time.monotonic() + 30
    while "Foxglove: open ws://127.0.0.1" not in fox.log():
        assert fox.alive() and time.monotonic() < deadline, fox.log()
        time.sleep(0.05)
    client = FoxgloveClient(f"ws://127.0.0.1:{port}")
    stop = threading.Event()

    def drive() -> None:        # a velocity command at the frame rate, as a drive would
        seq = 0
        while not stop.wait(1 / fps):
            cluster.put(keys.cmd_vel_key("robot"), messages.encode(messages.CmdVel(
                robot="robot", seq=seq, stamp_ns=time.time_ns(), linear_x_mps=0.3,
                angular_z_radps=-0.2)))
            seq += 1

    driver = threading.Thread(target=drive, daemon=True)
    try:
        cluster.start("camera", "--source", "sample", "--loop", "--fps", str(fps),
                      "--robot", "robot")
        driver.start()
        # the baseline: what the bus carried in the same seconds (on this host, now)
        bus = {f"foxglove/robot/{w}": cluster.collect(key) for w, key in (
            ("left", keys.pair_key("robot")), ("disparity", keys.disparity_key("robot")),
            ("direction", keys.direction_key("robot")), ("cmd_vel", keys.cmd_vel_key("robot")))}
        topics = list(bus)
        deadline = time.monotonic() + 60
        while not all(len(client.messages(t)) >= 5 for t in topics):
            assert time.monotonic() < deadline, (
                {t: len(client.messages(t)) for t in topics}, cluster.logs())
            time.sleep(0.1)
        start = {t: len(client.messages(t)) for t in topics}
        on_bus = {t: len(bus[t].values()) for t in topics}
        time.sleep(4.0)
        got = {t: len(client.messages(t)) - start[t] for t in topics}
        sent = {t: len(bus[t].values()) - on_bus[t] for t in topics}
        print(f"\nFoxglove messages per bus message in 4 s: {got} of {sent}")
        for t in topics:    # each bus message becomes one Foxglove message (+-2 at the edges)
            assert sent[t] >= 4, (sent, cluster.logs())
            assert 0.8 * sent[t] - 2 <= got[t] <= sent[t] + 2, (got, sent, cluster.logs())
    finally:
        stop.set()
        client.close()
    assert client.ws.subprotocol in SUBPROTOCOLS
    assert client.server_info is not None and client.server_info["name"] == "stereonav"
    schemas = {ch["topic"]: (ch["schemaName"], ch["encoding"])
               for ch in client.channels.values()}
    assert schemas["foxglove/robot/left"] == ("foxglove.CompressedImage", "protobuf")
    assert schemas["foxglove/robot/disparity"] == ("foxglove.CompressedImage", "protobuf")
    assert schemas["foxglove/robot/direction"] == ("stereonav.Direction.v1", "json")
    assert schemas["foxglove/robot/cmd_vel"] == ("stereonav.CmdVel.v1", "json")
    _, log_time, data = client.messages("foxglove/robot/disparity")[-1]
    assert abs(log_time - time.time_ns()) < 30e9          # the frame's capture stamp
    image = cv2.imdecode(np.frombuffer(decode_compressed_image(data)["data"], np.uint8),
                         cv2.IMREAD_COLOR)
    assert image.shape == (240, 320, 3)
    body = json.loads(client.messages("foxglove/robot/direction")[-1][2])
    assert body["robot"] == "robot" and -30 <= body["angle_deg"] <= 30
    vel = json.loads(client.messages("foxglove/robot/cmd_vel")[-1][2])
    assert (vel["linear_x_mps"], vel["angular_z_radps"]) == (0.3, -0.2)


def test_a_port_in_use_is_one_readable_line() -> None:
    import socket

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        with pytest.raises(RuntimeError) as info:
            foxglove.start_server(name="test", host="127.0.0.1", port=port)
    assert foxglove_live.server_error(info.value, "127.0.0.1", port) == (
        f"port {port} is in use on 127.0.0.1 (another stereonav foxglove or Foxglove "
        "bridge?): stop it, or serve on another port with --serve 127.0.0.1:PORT")
    # the Origin gate in front of it binds --serve itself: Python's OSError, same line
    taken = OSError(98, "Address already in use")
    assert foxglove_live.server_error(taken, "0.0.0.0", 8765).startswith(
        "port 8765 is in use on 0.0.0.0 (another stereonav foxglove")
    assert foxglove_live.server_error(RuntimeError(
        "FoxgloveError: Failed to bind port: Cannot assign requested address (os error 99)"),
        "10.9.9.9", 8765).startswith("10.9.9.9 is not an address of this machine")
    assert foxglove_live.server_error(RuntimeError("FoxgloveError: something new\nmore"),
                                      "::1", 8765) == (
        "cannot serve Foxglove on [::1]:8765: something new")


# --------------------------------------------------------------------------- hostile viewers

def test_which_origins_may_connect() -> None:
    from stereonav.tools.inspect.foxglove_gate import origin_allowed, origin_of

    assert origin_allowed(None)                                   # not a browser
    for ok in ("http://localhost:3000", "https://127.0.0.1", "http://[::1]:8080",
               "http://127.0.0.2", "http://app.localhost"):
        assert origin_allowed(ok), ok
    for bad in ("https://evil.example", "http://192.168.1.5", "null", "file://",
                "http://localhost.evil.example", "ws://localhost", "http://[bad"):
        assert not origin_allowed(bad), bad
    assert origin_allowed("https://app.foxglove.dev/", ["https://app.foxglove.dev"])
    assert not origin_allowed("https://app.foxglove.dev.evil", ["https://app.foxglove.dev"])
    assert origin_of(b"GET / HTTP/1.1\r\nHost: x\r\norigin: https://a.b\r\n\r\n") == "https://a.b"
    assert origin_of(b"GET / HTTP/1.1\r\nHost: x\r\n\r\n") is None


def test_a_web_page_of_another_origin_cannot_read_the_camera() -> None:
    """Any WebSocket Origin was accepted: a web page open on the laptop could read the
    live camera. Now the handshake is refused with 403 unless loopback or allowed."""
    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    from stereonav.tools.inspect.foxglove_gate import OriginGate

    context = foxglove.Context()
    server = foxglove.start_server(name="t", host="127.0.0.1", port=0, context=context)
    gate = OriginGate("127.0.0.1", 0, ("127.0.0.1", server.port), ["https://app.foxglove.dev"])
    url = f"ws://127.0.0.1:{gate.port}"
    try:
        for origin in (None, "http://localhost:5173", "https://app.foxglove.dev"):
            with connect(url, subprotocols=[*SUBPROTOCOLS], origin=origin,  # type: ignore[arg-type]
                         open_timeout=10) as conn:
                hello = json.loads(conn.recv(timeout=10))
                assert hello["op"] == "serverInfo", (origin, hello)
        with pytest.raises(InvalidStatus) as err:
            connect(url, subprotocols=[*SUBPROTOCOLS], origin="https://evil.example",  # type: ignore[arg-type]
                    open_timeout=10)
        assert err.value.response.status_code == 403 and gate.refused == 1
    finally:
        gate.close()
        server.stop()


def test_channels_for_made_up_robots_are_bounded_and_closed_when_they_go_quiet() -> None:
    """With --robot '*', 15,000 made-up ids made 60,000 channels (RSS 71 -> 230 MB, 60.5 MB
    of advertise per new client). Now at most --max-robots robots get channels; the others
    are refused before their payload is copied; a silent robot's channels are closed."""
    from types import SimpleNamespace

    from stereonav.common.logic.slots import RobotGate

    now = [1000.0]
    gate = RobotGate(16, None, 10.0, clock=lambda: now[0])
    bridge = foxglove_live.Bridge(foxglove.Context(), gate=gate)

    class Payload:
        def __init__(self, data: bytes) -> None:
            self.data, self.copies = data, 0

        def to_bytes(self) -> bytes:
            self.copies += 1
            return self.data

    payloads = []
    for i in range(200):
        robot = f"fake{i}"
        payload = Payload(messages.encode(dataclasses_replace(_direction(1), robot=robot)))
        payloads.append(payload)
        bridge.on_sample(SimpleNamespace(key_expr=keys.direction_key(robot), payload=payload))
        while bridge.pump(0.0):
            pass
    assert len(bridge.channels) == 16 * len(foxglove_live.KINDS)
    assert bridge.rejected == {"too_many_robots": 184}
    assert sum(p.copies for p in payloads) == 16                  # the refused: never copied
    now[0] += 11.0
    gone = bridge.forget_silent(now=now[0])
    assert len(gone) == 16 and bridge.channels == {}
    bridge.on_sample(SimpleNamespace(key_expr=keys.direction_key("real"), payload=Payload(
        messages.encode(dataclasses_replace(_direction(2), robot="real")))))
    while bridge.pump(0.0):
        pass
    # every bridged kind's channel, for the robot that came back (scan and odom too)
    assert set(bridge.channels) == {f"foxglove/real/{k}" for k in ("left", "disparity",
                                                                  "direction", "cmd_vel",
                                                                  "scan", "odom")}


def dataclasses_replace(obj: Any, **changes: Any) -> Any:
    import dataclasses

    return dataclasses.replace(obj, **changes)
