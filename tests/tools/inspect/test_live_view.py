"""``stereonav view --live`` (tools/inspect/live_view.py): the HTTP endpoints in-process,
then the page in headless Chromium fed by synthetic messages published by the test on a
loopback Zenoh router."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
import zenoh

from stereonav.common.wire import images, messages
from stereonav.tools.inspect import live_view
from tests.support import free_port

ROOT = Path(__file__).resolve().parents[3]
W, H = 160, 120


def frame_payloads(i: int, robot: str = "robot") -> tuple[bytes, bytes, bytes]:
    stamp = time.time_ns()
    left = np.random.default_rng(i).integers(0, 256, (H, W), dtype=np.uint8)
    disp = np.zeros((H, W), np.uint8)
    disp[:, 60:100] = 40
    return (
        messages.encode_pair(images.pair_from_images(left, left, robot=robot, seq=i,
                                                       stamp_ns=stamp)),
        messages.encode_disparity(images.disparity_from_array(
            disp, robot=robot, seq=i, stamp_ns=stamp, max_disparity=64)),
        messages.encode_direction(messages.Direction(
            robot=robot, seq=i, stamp_ns=stamp, angle_deg=-17.1 + (i % 5), backward=0.5,
            action="left", left_pct=8.75, center_pct=89.62, right_pct=44.53,
            latency_ms=25.0)),
    )


# ------------------------------------------------------------------ endpoints, in-process


@pytest.fixture
def live() -> Iterator[tuple[live_view.LiveState, str]]:
    state = live_view.LiveState("robot", decision_wait_s=0.05)
    server = live_view.make_server(state, "127.0.0.1", 0)
    threads = [threading.Thread(target=state.render_loop, daemon=True),
               threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.05},
                                daemon=True)]
    for t in threads:
        t.start()
    try:
        yield state, f"http://127.0.0.1:{server.server_address[1]}"
    finally:
        state.stop.set()
        server.shutdown()
        server.server_close()
        for t in threads:
            t.join(5)


def feed(state: live_view.LiveState, i: int) -> None:
    pair, disp, direction = frame_payloads(i)
    state.on_pair(pair)
    state.on_disparity(disp)
    state.on_direction(direction)


def test_frame_long_poll_state_and_static_files(live: tuple[live_view.LiveState, str]) -> None:
    state, base = live
    assert state.frame_id == 0
    with urllib.request.urlopen(f"{base}/frame.jpg?after=0&timeout=0.2") as r:
        assert r.status == 204                             # nothing rendered yet
    feed(state, 0)
    with urllib.request.urlopen(f"{base}/frame.jpg?after=0&timeout=5") as r:
        assert r.headers["Content-Type"] == "image/jpeg"
        assert (r.headers["X-Frame-Id"], r.headers["X-Seq"]) == ("1", "0")
        img = cv2.imdecode(np.frombuffer(r.read(), np.uint8), cv2.IMREAD_COLOR)
    # the live frame is the same view as the offline render (zoomed to 320 px panels)
    assert img.shape[1] == 2 * 2 * W
    # long poll: the request for the next frame returns when it is rendered
    threading.Timer(0.3, feed, (state, 1)).start()
    t = time.monotonic()
    with urllib.request.urlopen(f"{base}/frame.jpg?after=1&timeout=5") as r:
        assert r.headers["X-Seq"] == "1"
    assert 0.2 < time.monotonic() - t < 3
    with urllib.request.urlopen(f"{base}/state.json") as r:
        st = json.load(r)
    assert st["received"] == {"pair": 2, "disparity": 2, "direction": 2, "scan": 0}
    assert st["scan"] is None
    assert st["direction"]["seq"] == 1 and st["direction"]["action"] == "left"
    assert [d["seq"] for d in st["history"]] == [0, 1]
    for path, ctype in (("/", "text/html"), ("/view.js", "text/javascript"),
                        ("/view.css", "text/css")):
        with urllib.request.urlopen(base + path) as r:
            assert r.headers["Content-Type"].startswith(ctype)
            assert len(r.read()) > 500
    with pytest.raises(urllib.error.HTTPError) as err:
        urllib.request.urlopen(f"{base}/secret")
    assert err.value.code == 404


def test_events_and_mjpeg_streams(live: tuple[live_view.LiveState, str]) -> None:
    state, base = live
    feed(state, 0)
    events = urllib.request.urlopen(f"{base}/events", timeout=5)
    assert events.headers["Content-Type"] == "text/event-stream"
    assert events.readline() == b"retry: 1000\n"
    threading.Timer(0.2, feed, (state, 5)).start()
    lines = [events.readline() for _ in range(4)]
    assert lines[1] == b"event: direction\n"
    data = json.loads(lines[2].removeprefix(b"data: "))
    assert data["seq"] == 5 and data["angle_deg"] == pytest.approx(-17.1)
    events.close()
    mjpeg = urllib.request.urlopen(f"{base}/stream.mjpg", timeout=5)
    assert mjpeg.headers["Content-Type"].startswith("multipart/x-mixed-replace")
    threading.Timer(0.2, feed, (state, 6)).start()
    assert mjpeg.readline() == b"--stereonavframe\r\n"
    assert mjpeg.readline() == b"Content-Type: image/jpeg\r\n"
    length = int(mjpeg.readline().split(b":")[1])
    mjpeg.readline()
    jpeg = mjpeg.read(length)
    assert cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR) is not None
    mjpeg.close()


def scan_payload(i: int, stamp_ns: int, robot: str = "robot") -> bytes:
    ranges = np.full(40, np.inf, np.float32)
    ranges[25:30] = 1.2                         # left of centre
    ranges[:3] = np.nan
    return messages.encode_scan(messages.Scan(robot, i, stamp_ns, -0.5, 1 / 39, 0.2, 3.0,
                                              ranges))


def test_scans_add_a_panel_and_a_brief_to_each_frame(
        live: tuple[live_view.LiveState, str]) -> None:
    state, base = live
    pair, disp, direction = frame_payloads(0)
    stamp = messages.decode_pair(pair).stamp_ns
    state.on_scan(scan_payload(0, stamp))           # a planner's scan, before the map
    state.on_pair(pair)
    state.on_disparity(disp)
    state.on_direction(direction)
    with urllib.request.urlopen(f"{base}/frame.jpg?after=0&timeout=5") as r:
        brief = json.loads(r.headers["X-Scan"])
        img = cv2.imdecode(np.frombuffer(r.read(), np.uint8), cv2.IMREAD_COLOR)
    assert img.shape[1] == 3 * 2 * W                        # image, map, scan
    assert brief["rays"] == 40 and brief["nearest_m"] == pytest.approx(1.2)
    assert brief["nearest_deg"] > 0 and brief["unknown_pct"] == pytest.approx(7.5)
    # a later frame whose scan never comes keeps three panels, all unknown
    pair, disp, direction = frame_payloads(1)
    state.on_pair(pair)
    state.on_disparity(disp)
    state.on_direction(direction)
    with urllib.request.urlopen(f"{base}/frame.jpg?after=1&timeout=5") as r:
        assert json.loads(r.headers["X-Scan"])["unknown_pct"] == 100.0
        img = cv2.imdecode(np.frombuffer(r.read(), np.uint8), cv2.IMREAD_COLOR)
    assert img.shape[1] == 3 * 2 * W
    with urllib.request.urlopen(f"{base}/state.json") as r:
        st = json.load(r)
    assert st["received"]["scan"] == 1 and st["scan"]["nearest_m"] == pytest.approx(1.2)
    state.on_scan(b"\x91\x01")                                # not a map: counted
    assert state.rejected == {"not_a_map": 1}


def test_bad_payloads_are_counted_not_fatal(live: tuple[live_view.LiveState, str]) -> None:
    state, base = live
    state.on_pair(b"\xc1")
    state.on_direction(b"\x91\x01")                        # [1]: not a map
    feed(state, 3)
    with urllib.request.urlopen(f"{base}/frame.jpg?after=0&timeout=5") as r:
        assert r.headers["X-Seq"] == "3"
    assert state.rejected == {"not_msgpack": 1, "not_a_map": 1}


def test_pairs_alone_are_shown_without_a_disparity_service(
        live: tuple[live_view.LiveState, str]) -> None:
    state, base = live
    state.last_disparity_at = time.monotonic() - 5
    state.on_pair(frame_payloads(9)[0])
    with urllib.request.urlopen(f"{base}/frame.jpg?after=0&timeout=5") as r:
        assert r.headers["X-Seq"] == "9"


def test_server_binds_only_the_address_given() -> None:
    state = live_view.LiveState("robot")
    server = live_view.make_server(state, "127.0.0.1", 0)
    try:
        assert server.server_address[0] == "127.0.0.1"
    finally:
        server.server_close()
    busy = free_port()
    with __import__("socket").create_server(("127.0.0.1", busy)), \
            pytest.raises(live_view.LiveViewError, match="cannot serve"):
        live_view.make_server(state, "127.0.0.1", busy)


def test_parse_address() -> None:
    assert live_view.parse_address("127.0.0.1:8080") == ("127.0.0.1", 8080)
    assert live_view.parse_address("[::1]:0") == ("::1", 0)
    for bad, words in (("127.0.0.1:http", "bad port"), ("localhost", "HOST:PORT"),
                       (":80", "HOST:PORT"), ("127.0.0.1:70000", "out of range")):
        with pytest.raises(live_view.LiveViewError, match=words):
            live_view.parse_address(bad)


# ------------------------------------------------------------------------ the real page


CHROMIUM_MISSING = ("headless Chromium is not installed: the live page is checked without "
                    "a browser only (install it with: apt-get install chromium; tests never "
                    "install system packages)")


def chromium() -> str:
    """Path of Chromium, else skip saying what to install (never installs anything)."""
    found = shutil.which("chromium") or shutil.which("chromium-browser")
    if not found:
        pytest.skip(CHROMIUM_MISSING)
    return found


def test_a_missing_chromium_skips_and_installs_nothing(monkeypatch: pytest.MonkeyPatch) -> None:
    """As root with apt-get at hand (the new-user trial), the test command must still only
    skip: it once apt-installed about 100 packages from here."""
    ran: list[object] = []
    monkeypatch.setattr(shutil, "which", lambda name: "/usr/bin/apt-get"
                        if name == "apt-get" else None)
    monkeypatch.setattr(os, "geteuid", lambda: 0)
    monkeypatch.setattr(subprocess, "run", lambda *a, **k: ran.append(a))
    monkeypatch.setattr(subprocess, "Popen", lambda *a, **k: ran.append(a))
    with pytest.raises(pytest.skip.Exception, match="apt-get install chromium"):
        chromium()
    assert ran == []


class Cdp:
    """A minimal Chrome DevTools Protocol client over ``--remote-debugging-pipe``."""

    def __init__(self, binary: str, profile: Path) -> None:
        cmd_r, self._cmd_w = os.pipe()        # we write commands; chromium reads fd 3
        self._out_r, out_w = os.pipe()        # chromium writes replies on fd 4
        args = [binary, "--headless=new", "--no-sandbox", "--disable-gpu",
                "--disable-background-networking", "--disable-component-update",
                "--disable-sync", "--no-first-run", "--disable-extensions",
                "--disable-breakpad", "--disable-crash-reporter",
                "--remote-debugging-pipe", f"--user-data-dir={profile}", "about:blank"]
        shell = 'exec "$@" 3<&"$CDP_IN" 4>&"$CDP_OUT"'
        env = {**os.environ, "CDP_IN": str(cmd_r), "CDP_OUT": str(out_w)}
        self.proc = subprocess.Popen(["bash", "-c", shell, "chromium", *args],
                                     pass_fds=(cmd_r, out_w), env=env,
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                     start_new_session=True)
        os.close(cmd_r)
        os.close(out_w)
        self._buf = b""
        self._id = 0

    def call(self, method: str, params: dict[str, Any] | None = None,
             session: str | None = None, timeout: float = 20.0) -> dict[str, Any]:
        self._id += 1
        msg: dict[str, Any] = {"id": self._id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        os.write(self._cmd_w, json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + timeout
        while True:
            while b"\0" in self._buf:
                raw, self._buf = self._buf.split(b"\0", 1)
                reply = json.loads(raw)
                if reply.get("id") == self._id:
                    if "error" in reply:
                        raise AssertionError(f"{method}: {reply['error']}")
                    return reply.get("result", {})
            if time.monotonic() > deadline:
                raise AssertionError(f"no reply to {method} in {timeout} s")
            import select

            ready, _, _ = select.select([self._out_r], [], [], 0.5)
            if ready:
                chunk = os.read(self._out_r, 1 << 16)
                if not chunk:
                    raise AssertionError("chromium closed the DevTools pipe")
                self._buf += chunk

    def close(self) -> None:
        try:
            os.write(self._cmd_w, json.dumps({"id": 0, "method": "Browser.close"}).encode()
                     + b"\0")
            self.proc.wait(5)
        except (OSError, subprocess.TimeoutExpired):
            pass
        try:                                  # the browser's own children, if any are left
            os.killpg(self.proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        if self.proc.poll() is None:
            self.proc.wait(5)
        for fd in (self._cmd_w, self._out_r):
            try:
                os.close(fd)
            except OSError:
                pass


PAGE_STATE = """JSON.stringify((() => {
  const img = document.getElementById('frame');
  const c = document.getElementById('plot');
  const px = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
  let lit = 0;
  for (let i = 0; i < px.length; i += 4) if (px[i] > 120 || px[i + 2] > 120) lit++;
  return {frames: +document.body.dataset.frames, directions: +document.body.dataset.directions,
          src: img.src, width: img.naturalWidth, height: img.naturalHeight,
          action: document.getElementById('action').textContent,
          angle: document.getElementById('angle').textContent,
          windows: document.getElementById('windows').textContent,
          connection: document.getElementById('connection').textContent, plot: lit,
          imgHidden: img.hidden,
          waiting: document.getElementById('waiting').hidden ? ''
                   : document.getElementById('waiting').textContent};
})())"""


@pytest.mark.slow
def test_page_in_headless_chromium_shows_live_frames(tmp_path: Path) -> None:
    binary = chromium()
    zport, hport = free_port(), free_port()
    conf = zenoh.Config.from_json5(json.dumps({
        "mode": "router", "listen": {"endpoints": [f"tcp/127.0.0.1:{zport}"]},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}}}))
    stop = threading.Event()
    with zenoh.open(conf) as session:
        proc = subprocess.Popen(
            [sys.executable, "-m", "stereonav.tools.cli", "view", "--live", "--serve",
             f"127.0.0.1:{hport}", "--connect", f"tcp/127.0.0.1:{zport}"],
            cwd=ROOT, env={**os.environ, "PYTHONUNBUFFERED": "1"},
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        cdp = None
        publisher = None
        try:
            pubs = [session.declare_publisher(f"stereonav/robot/{k}")
                    for k in ("pair", "disparity", "direction")]
            deadline = time.monotonic() + 30
            while not all(p.matching_status.matching for p in pubs):
                assert proc.poll() is None, proc.communicate()[1]
                assert time.monotonic() < deadline, "the live view did not subscribe"
                time.sleep(0.05)

            def publish() -> None:
                i = 0
                while not stop.is_set():
                    for pub, payload in zip(pubs, frame_payloads(i), strict=True):
                        pub.put(payload)
                    i += 1
                    stop.wait(0.1)                     # 10 fps

            publisher = threading.Thread(target=publish, daemon=True)
            cdp = Cdp(binary, tmp_path / "profile")
            target = cdp.call("Target.createTarget", {"url": f"http://127.0.0.1:{hport}/"})
            sid = cdp.call("Target.attachToTarget", {"targetId": target["targetId"],
                                                     "flatten": True})["sessionId"]

            def page() -> dict[str, Any]:
                result = cdp.call("Runtime.evaluate", {"expression": PAGE_STATE,
                                                       "returnByValue": True}, sid)
                return json.loads(result["result"].get("value") or "{}") or {}

            # before the first frame: a waiting state, not "frames 0" and a broken image
            deadline = time.monotonic() + 30
            before: dict[str, Any] = {}
            while time.monotonic() < deadline:
                try:
                    before = page()
                except AssertionError:
                    before = {}
                if before.get("connection") == "connected, waiting for frames":
                    break
                time.sleep(0.25)
            assert before.get("imgHidden") is True and before.get("frames") == 0, before
            assert before["waiting"].startswith("connected; no frame yet: is a camera"), before
            publisher.start()

            deadline = time.monotonic() + 30
            state: dict[str, Any] = {}
            while time.monotonic() < deadline:
                try:
                    state = page()
                except AssertionError:
                    state = {}
                if state.get("frames", 0) >= 5 and state.get("directions", 0) >= 5:
                    break
                time.sleep(0.25)
            assert state.get("frames", 0) >= 5, state
            first = state["frames"]
            deadline = time.monotonic() + 10              # it keeps updating (~10 fps when
            later = page()                                # the machine is not loaded)
            while ((later["frames"] < first + 5 or later.get("directions", 0) < 10)
                   and time.monotonic() < deadline):
                time.sleep(0.2)
                later = page()
        finally:
            stop.set()
            if publisher is not None:
                publisher.join(5)
            if cdp is not None:
                cdp.close()
            proc.send_signal(signal.SIGINT)
            try:
                _, err = proc.communicate(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                _, err = proc.communicate()
    assert proc.returncode == 0, err
    assert later["frames"] >= first + 5
    assert later["imgHidden"] is False and later["waiting"] == ""
    assert later["src"].startswith("blob:http://127.0.0.1")
    assert (later["width"], later["height"]) == (4 * W, later["height"])
    assert later["height"] > 2 * H
    assert later["action"] == "TURN LEFT"
    assert later["windows"] == "8.8 / 89.6 / 44.5 %"
    assert later["directions"] >= 10 and later["connection"] == "live"
    assert later["plot"] > 500                             # lines drawn on the canvas
