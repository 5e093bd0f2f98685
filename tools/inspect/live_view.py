"""``stereonav view --live``: the live page of one robot, served over HTTP.

``stereonav view --live --serve 127.0.0.1:8080`` subscribes to one robot and serves a small
page (tools/web/) with the view ``stereonav view`` renders for recordings, updated at the
frame rate, and a plot of the recent angle and move-backwards indicator. Endpoints: ``/``
(page), ``/frame.jpg?after=N`` (the next rendered frame after id N, long-polled; headers
``X-Frame-Id``, ``X-Seq``, and ``X-Scan`` when scans are on the bus: the frame's scan in
brief, as JSON), ``/stream.mjpg`` (MJPEG for players without JavaScript),
``/events`` (server-sent events: one ``direction`` event per decision), ``/state.json``
(latest decision, recent history, counters, the latest scan in brief). When a scan is on
the bus (``stereonav/<robot>/scan``, as a planner publishes them) the view gains its third
panel, the scan from above, and the page a line on it. The server binds only to the
address given.

Imported by :func:`stereonav.tools.inspect.view.main` only for ``--live``.
"""

from __future__ import annotations

import json
import logging
import socket
import sys
import threading
import time
from collections import OrderedDict, deque
from collections.abc import Sequence
from dataclasses import asdict
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from typing import Any
from urllib.parse import parse_qs, urlsplit

import cv2

from stereonav.common.bus.config import zenoh_config
from stereonav.common.bus.session import run_session
from stereonav.common.errors import UsageError
from stereonav.common.media import render
from stereonav.common.method import traversability
from stereonav.common.perception.scan import describe
from stereonav.common.runtime.process import run_until_signal
from stereonav.common.wire import images, keys, messages

log = logging.getLogger(__name__)


class LiveViewError(UsageError):
    """A ``--serve`` address that cannot be used."""

HISTORY = 600                       # directions kept for the live plot


class LiveState:
    """What the live page shows: the latest messages of one robot and the rendered frame.

    Zenoh callbacks call :meth:`on_pair` / :meth:`on_disparity` / :meth:`on_direction`;
    a render thread (:meth:`render_loop`) turns the freshest disparity map (with its pair
    and decision) into a JPEG; HTTP handlers wait on :attr:`cond` for new frames/decisions.
    """

    def __init__(self, robot: str, *, border: int = traversability.DEFAULT_BORDER,
                 decision_wait_s: float = 0.15, jpeg_quality: int = 80) -> None:
        self.robot = robot
        self.border = border
        self.decision_wait_s = decision_wait_s
        self.jpeg_quality = jpeg_quality
        self.cond = threading.Condition()
        self.stop = threading.Event()
        self.pairs: OrderedDict[tuple[int, int], messages.Pair] = OrderedDict()
        self.directions: OrderedDict[tuple[int, int], messages.Direction] = OrderedDict()
        self.scans: OrderedDict[tuple[int, int], messages.Scan] = OrderedDict()
        self.last_scan: messages.Scan | None = None
        self.frame_scan: dict[str, Any] | None = None
        self.disparity: messages.Disparity | None = None
        self.disparity_at = 0.0
        self.pair_only: messages.Pair | None = None
        self.last_disparity_at = 0.0
        self.pairs_alone_since: float | None = None     # first pair since the last map
        self.history: deque[dict[str, Any]] = deque(maxlen=HISTORY)
        self.direction_count = 0
        self.frame_jpeg: bytes | None = None
        self.frame_id = 0
        self.frame_seq: int | None = None
        self.received = {kind: 0 for kind in ("pair", "disparity", "direction", "scan")}
        self.rejected: dict[str, int] = {}
        self.started = time.monotonic()

    # -------------------------------------------------------------------- bus callbacks
    def _reject(self, kind: str, exc: messages.MessageError) -> None:
        with self.cond:
            self.rejected[exc.reason] = self.rejected.get(exc.reason, 0) + 1
        log.warning("rejected %s payload: %s", kind, exc)

    def on_pair(self, payload: Any) -> None:
        try:
            pair = messages.decode_pair(payload)
        except messages.MessageError as exc:
            self._reject("pair", exc)
            return
        with self.cond:
            self.received["pair"] += 1
            self.pairs[(pair.seq, pair.stamp_ns)] = pair
            while len(self.pairs) > 16:
                self.pairs.popitem(last=False)
            self.pair_only = pair
            if self.pairs_alone_since is None:
                self.pairs_alone_since = time.monotonic()
            self.cond.notify_all()

    def on_disparity(self, payload: Any) -> None:
        try:
            disp = messages.decode_disparity(payload)
        except messages.MessageError as exc:
            self._reject("disparity", exc)
            return
        with self.cond:
            self.received["disparity"] += 1
            self.disparity = disp
            self.disparity_at = self.last_disparity_at = time.monotonic()
            self.pairs_alone_since = None
            self.cond.notify_all()

    def on_direction(self, payload: Any) -> None:
        try:
            d = messages.decode_direction(payload)
        except messages.MessageError as exc:
            self._reject("direction", exc)
            return
        with self.cond:
            self.received["direction"] += 1
            self.directions[(d.seq, d.stamp_ns)] = d
            while len(self.directions) > 64:
                self.directions.popitem(last=False)
            self.history.append({"t": round(time.monotonic() - self.started, 3),
                                 **asdict(d)})
            self.direction_count += 1
            self.cond.notify_all()

    def on_scan(self, payload: Any) -> None:
        try:
            scan = messages.decode_scan(payload)
        except messages.MessageError as exc:
            self._reject("scan", exc)
            return
        with self.cond:
            self.received["scan"] += 1
            self.scans[(scan.seq, scan.stamp_ns)] = scan
            while len(self.scans) > 64:
                self.scans.popitem(last=False)
            self.last_scan = scan
            self.cond.notify_all()

    # ------------------------------------------------------------------------ rendering
    def _scan_for(self, key: tuple[int, int]) -> messages.Scan | None:
        """The scan of frame ``key``; once scans are on the bus, an all-unknown one for a
        frame without its own (the view keeps its three panels); None before any."""
        scan = self.scans.get(key)
        if scan is None and self.last_scan is not None:
            return render.unknown_scan_like(self.last_scan)
        return scan

    def _next_job(self) -> tuple[messages.Pair | None, messages.Disparity | None,
                                 messages.Direction | None, messages.Scan | None] | None:
        """Under the lock: what to render now, or None (nothing new or not yet ready)."""
        now = time.monotonic()
        disp = self.disparity
        if disp is not None:
            key = (disp.seq, disp.stamp_ns)
            direction = self.directions.get(key)
            waiting = direction is None or (self.last_scan is not None
                                            and key not in self.scans)
            if waiting and now - self.disparity_at < self.decision_wait_s:
                return None
            self.disparity = None
            self.pair_only = None
            return self.pairs.get(key), disp, direction, self._scan_for(key)
        alone = self.pairs_alone_since
        if (self.pair_only is not None and alone is not None and now - alone > 1.0
                and now - self.last_disparity_at > 1.0):
            pair, self.pair_only = self.pair_only, None       # no disparity service running
            key = (pair.seq, pair.stamp_ns)
            return pair, None, self.directions.get(key), self._scan_for(key)
        return None

    def render_once(self, job: tuple[Any, Any, Any, Any]) -> None:
        pair, disp, direction, scan = job
        left = None
        if pair is not None:
            try:
                left = images.pair_images(pair)[0]
            except messages.MessageError as exc:
                log.warning("cannot decode pair %s: %s", pair.seq, exc)
        disp_arr = images.disparity_array(disp) if disp is not None else None
        max_d = disp.max_disparity if disp is not None else 64
        seq = disp.seq if disp is not None else (pair.seq if pair is not None else None)
        image = render.render_view(left, disp_arr, max_d, direction, border=self.border,
                                   title=f"{self.robot}  seq {seq}", scan=scan)
        jpeg = render.encode_jpeg(image, self.jpeg_quality)
        brief = None if scan is None else describe(scan)
        with self.cond:
            self.frame_jpeg = jpeg
            self.frame_id += 1
            self.frame_seq = seq
            self.frame_scan = brief
            self.cond.notify_all()

    def render_loop(self) -> None:
        while not self.stop.is_set():
            with self.cond:
                job = self._next_job()
                if job is None:
                    self.cond.wait(0.05)
                    continue
            try:
                self.render_once(job)
            except (ValueError, cv2.error) as exc:
                log.warning("cannot render a frame: %s", exc)

    # ---------------------------------------------------------------------- for HTTP
    def wait_frame(self, after: int, timeout: float) -> tuple[int, int | None, bytes | None]:
        deadline = time.monotonic() + timeout
        with self.cond:
            while self.frame_id <= after and not self.stop.is_set():
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                self.cond.wait(min(left, 0.25))
            return self.frame_id, self.frame_seq, self.frame_jpeg

    def frame_scan_brief(self) -> dict[str, Any] | None:
        """The scan of the latest rendered frame in brief (None: no scans on the bus)."""
        with self.cond:
            return None if self.frame_scan is None else dict(self.frame_scan)

    def wait_directions(self, after: int, timeout: float) -> tuple[int, list[dict[str, Any]]]:
        """(count, decisions after the ``after``-th) waiting up to ``timeout`` for one."""
        deadline = time.monotonic() + timeout
        with self.cond:
            while self.direction_count <= after and not self.stop.is_set():
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                self.cond.wait(min(left, 0.25))
            new = min(self.direction_count - after, len(self.history))
            items = list(self.history)[len(self.history) - new:] if new > 0 else []
            return self.direction_count, items

    def state(self) -> dict[str, Any]:
        with self.cond:
            latest = self.history[-1] if self.history else None
            return {
                "robot": self.robot,
                "frame_id": self.frame_id,
                "frame_seq": self.frame_seq,
                "direction": latest,
                "history": list(self.history)[-200:],
                "received": dict(self.received),
                "rejected": dict(self.rejected),
                "scan": None if self.last_scan is None else describe(self.last_scan),
                "uptime_s": round(time.monotonic() - self.started, 1),
            }


def _web_file(name: str) -> bytes:
    return (resources.files("stereonav.tools.inspect") / "web" / name).read_bytes()


_STATIC = {
    "/": ("index.html", "text/html; charset=utf-8"),
    "/index.html": ("index.html", "text/html; charset=utf-8"),
    "/view.js": ("view.js", "text/javascript; charset=utf-8"),
    "/view.css": ("view.css", "text/css; charset=utf-8"),
}


class ViewHandler(BaseHTTPRequestHandler):
    server_version = "stereonav-view"
    protocol_version = "HTTP/1.1"
    state: LiveState          # set on the subclass made by make_server

    def log_message(self, format: str, *args: Any) -> None:
        log.debug("%s %s", self.address_string(), format % args)

    def _send(self, status: int, body: bytes, ctype: str,
              headers: dict[str, str] | None = None) -> None:
        self.send_response(status)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        for k, v in (headers or {}).items():
            self.send_header(k, v)
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)

    def do_HEAD(self) -> None:
        self.do_GET()

    def do_GET(self) -> None:
        url = urlsplit(self.path)
        query = parse_qs(url.query)
        try:
            if url.path in _STATIC:
                name, ctype = _STATIC[url.path]
                self._send(200, _web_file(name), ctype)
            elif url.path == "/frame.jpg":
                self._frame(query)
            elif url.path == "/state.json":
                self._send(200, json.dumps(self.state.state()).encode(), "application/json")
            elif url.path == "/events":
                self._events()
            elif url.path == "/stream.mjpg":
                self._mjpeg()
            else:
                self._send(404, b"not found\n", "text/plain; charset=utf-8")
        except (BrokenPipeError, ConnectionResetError):
            log.debug("client %s went away", self.address_string())

    def _frame(self, query: dict[str, list[str]]) -> None:
        try:
            after = int(query.get("after", ["0"])[0])
            timeout = min(10.0, max(0.0, float(query.get("timeout", ["2"])[0])))
        except ValueError:
            self._send(400, b"after and timeout must be numbers\n", "text/plain; charset=utf-8")
            return
        frame_id, seq, jpeg = self.state.wait_frame(after, timeout)
        if jpeg is None or frame_id <= after:
            self.send_response(HTTPStatus.NO_CONTENT)
            self.send_header("X-Frame-Id", str(frame_id))
            self.send_header("Cache-Control", "no-store")
            self.send_header("Content-Length", "0")
            self.end_headers()
            return
        headers = {"X-Frame-Id": str(frame_id), "X-Seq": "" if seq is None else str(seq)}
        brief = self.state.frame_scan_brief()
        if brief is not None:
            headers["X-Scan"] = json.dumps(brief, separators=(",", ":"))
        self._send(200, jpeg, "image/jpeg", headers)

    def _stream_headers(self, ctype: str) -> None:
        self.send_response(200)
        self.send_header("Content-Type", ctype)
        self.send_header("Cache-Control", "no-store")
        self.send_header("Connection", "close")
        self.end_headers()
        self.close_connection = True

    def _events(self) -> None:
        self._stream_headers("text/event-stream")
        self.wfile.write(b"retry: 1000\n\n")
        self.wfile.flush()
        count = self.state.direction_count      # new decisions only: state.json has the rest
        last_write = time.monotonic()
        while not self.state.stop.is_set():
            count, items = self.state.wait_directions(count, 1.0)
            for item in items:
                self.wfile.write(b"event: direction\ndata: " + json.dumps(item).encode()
                                 + b"\n\n")
            if items:
                last_write = time.monotonic()
            elif time.monotonic() - last_write > 10:
                self.wfile.write(b": keep-alive\n\n")
                last_write = time.monotonic()
            self.wfile.flush()

    def _mjpeg(self) -> None:
        boundary = "stereonavframe"
        self._stream_headers(f"multipart/x-mixed-replace; boundary={boundary}")
        last = 0
        while not self.state.stop.is_set():
            frame_id, _seq, jpeg = self.state.wait_frame(last, 1.0)
            if jpeg is None or frame_id <= last:
                continue
            last = frame_id
            self.wfile.write(
                f"--{boundary}\r\nContent-Type: image/jpeg\r\nContent-Length: {len(jpeg)}"
                f"\r\n\r\n".encode() + jpeg + b"\r\n")
            self.wfile.flush()


def parse_address(text: str) -> tuple[str, int]:
    """``HOST:PORT`` (``[::1]:8080`` for IPv6) -> (host, port); LiveViewError if malformed."""
    host, sep, port_text = text.rpartition(":")
    if not sep or not host:
        raise LiveViewError(f"--serve takes HOST:PORT (e.g. 127.0.0.1:8080), not {text!r}")
    host = host.strip("[]")
    try:
        port = int(port_text)
    except ValueError:
        raise LiveViewError(f"bad port in --serve {text!r}") from None
    if not 0 <= port <= 65535:
        raise LiveViewError(f"port {port} out of range 0..65535")
    return host, port


def make_server(state: LiveState, host: str, port: int) -> ThreadingHTTPServer:
    """An HTTP server for ``state`` bound to (host, port) only (LiveViewError if it cannot)."""
    handler = type("BoundViewHandler", (ViewHandler,), {"state": state})
    family = socket.AF_INET6 if ":" in host else socket.AF_INET

    class Server(ThreadingHTTPServer):
        address_family = family
        daemon_threads = True
        allow_reuse_address = True

    try:
        return Server((host, port), handler)
    except OSError as exc:
        raise LiveViewError(f"cannot serve on {host}:{port}: {exc.strerror or exc}") from None


def serve_live(robot: str, host: str, port: int, *, border: int,
               mode: str | None = None, connect: Sequence[str] = (),
               listen: Sequence[str] = (), config_file: str | None = None) -> int:
    """Serve the live page of ``robot`` on ``host:port`` until SIGINT/SIGTERM (the Zenoh
    values are those of the shared flags)."""
    conf = zenoh_config(mode, connect, listen, config_file)
    state = LiveState(robot, border=border)
    server = make_server(state, host, port)
    if host not in ("127.0.0.1", "::1", "localhost"):
        log.warning("serving on %s: anyone who can reach it sees the camera (no password)", host)
    threads = [threading.Thread(target=state.render_loop, name="render", daemon=True),
               threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.2},
                                name="http", daemon=True)]

    def body(session: Any, stop: threading.Event) -> None:
        subs = [
            session.declare_subscriber(keys.pair_key(robot),
                                       lambda s: state.on_pair(s.payload.to_bytes())),
            session.declare_subscriber(keys.disparity_key(robot),
                                       lambda s: state.on_disparity(s.payload.to_bytes())),
            session.declare_subscriber(keys.direction_key(robot),
                                       lambda s: state.on_direction(s.payload.to_bytes())),
            session.declare_subscriber(keys.scan_key(robot),
                                       lambda s: state.on_scan(s.payload.to_bytes())),
        ]
        for t in threads:
            t.start()
        bound = server.server_address
        print(f"live view of robot {robot}: http://{_url_host(host)}:{bound[1]}/",
              file=sys.stderr, flush=True)
        run_until_signal(stop, period=0.2)
        for sub in subs:
            sub.undeclare()

    try:
        return run_session(conf, body, what="view", stop=state.stop)
    finally:
        state.stop.set()
        with state.cond:
            state.cond.notify_all()
        if threads[1].is_alive():
            server.shutdown()
        server.server_close()


def _url_host(host: str) -> str:
    return f"[{host}]" if ":" in host else host
