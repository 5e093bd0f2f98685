"""The door in front of the Foxglove server: a WebSocket upgrade whose ``Origin`` is not
allowed is refused (HTTP 403) before the Foxglove server ever sees it.

A browser sends the page's ``Origin`` with every WebSocket handshake, and any web page
open on the laptop may try ``ws://127.0.0.1:8765``: without this check it could read the
live camera. foxglove-sdk has no hook for the handshake, so its server listens on a free
loopback port only and this gate, on the address the user asked for, reads each
connection's HTTP request head (bounded: :data:`MAX_HEAD_BYTES`, :data:`HEAD_TIMEOUT_S`),
checks the Origin and then relays the bytes both ways unchanged (the protocol stays
foxglove-sdk's). Allowed: no Origin at all (not a browser: the Foxglove desktop app,
scripts), a loopback page (``http(s)://localhost``, ``127.0.0.0/8``, ``[::1]``, any port)
and the exact origins of ``--allow-origin`` (``https://app.foxglove.dev`` for Foxglove's
web app). At most :data:`MAX_CLIENTS` connections at a time.
"""

from __future__ import annotations

import ipaddress
import logging
import socket
import threading
from collections.abc import Iterable
from urllib.parse import urlsplit

log = logging.getLogger(__name__)

__all__ = ["HEAD_TIMEOUT_S", "MAX_CLIENTS", "MAX_HEAD_BYTES", "OriginGate", "origin_allowed",
           "origin_of"]

MAX_HEAD_BYTES = 16 * 1024
HEAD_TIMEOUT_S = 5.0
MAX_CLIENTS = 32
_FORBIDDEN = (b"HTTP/1.1 403 Forbidden\r\nContent-Type: text/plain\r\nConnection: close\r\n"
              b"Content-Length: %d\r\n\r\n%s")


def origin_of(head: bytes) -> str | None:
    """The ``Origin`` header of an HTTP request head (None when absent)."""
    for line in head.split(b"\r\n")[1:]:
        name, sep, value = line.partition(b":")
        if sep and name.strip().lower() == b"origin":
            return value.strip().decode("latin-1")
    return None


def _is_loopback(host: str) -> bool:
    if host == "localhost" or host.endswith(".localhost"):
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def origin_allowed(origin: str | None, allowed: Iterable[str] = ()) -> bool:
    """True for no Origin, a loopback http(s) origin, or one of ``allowed`` (exactly, case
    and a trailing slash aside)."""
    if origin is None:
        return True
    wanted = {a.strip().rstrip("/").lower() for a in allowed}
    if origin.rstrip("/").lower() in wanted:
        return True
    try:
        parts = urlsplit(origin)
        host = parts.hostname
    except ValueError:
        return False
    return parts.scheme in ("http", "https") and host is not None and _is_loopback(host)


class OriginGate:
    """Listens on ``(host, port)`` and relays allowed connections to ``upstream``
    (the Foxglove server on loopback). :meth:`close` stops it."""

    def __init__(self, host: str, port: int, upstream: tuple[str, int],
                 allowed: Iterable[str] = ()) -> None:
        self.upstream = upstream
        self.allowed = tuple(allowed)
        self.refused = 0
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        self._sock = socket.socket(family, socket.SOCK_STREAM)
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._sock.bind((host, port))
        self._sock.listen(16)
        self._sock.settimeout(0.2)
        self.port = int(self._sock.getsockname()[1])
        self._clients = threading.BoundedSemaphore(MAX_CLIENTS)
        self._closed = threading.Event()
        self._thread = threading.Thread(target=self._accept, name="foxglove-gate", daemon=True)
        self._thread.start()

    def _accept(self) -> None:
        while not self._closed.is_set():
            try:
                conn, _ = self._sock.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            if not self._clients.acquire(blocking=False):
                conn.close()
                log.warning("Foxglove: more than %d clients at once: one refused", MAX_CLIENTS)
                continue
            threading.Thread(target=self._serve, args=(conn,), daemon=True).start()

    def _serve(self, conn: socket.socket) -> None:
        try:
            head = self._read_head(conn)
            if head is None:
                return
            origin = origin_of(head)
            if not origin_allowed(origin, self.allowed):
                self.refused += 1
                text = f"Origin {origin} not allowed (stereonav foxglove --allow-origin)"
                conn.sendall(_FORBIDDEN % (len(text), text.encode()))
                log.warning("Foxglove: refused a connection from a page at %s (allow it with "
                            "--allow-origin %s)", origin, origin)
                return
            with socket.create_connection(self.upstream, timeout=5.0) as up:
                up.settimeout(None)
                conn.settimeout(None)
                up.sendall(head)
                self._relay(conn, up)
        except OSError as exc:
            log.debug("Foxglove client connection ended: %s", exc)
        finally:
            conn.close()
            self._clients.release()

    def _read_head(self, conn: socket.socket) -> bytes | None:
        conn.settimeout(HEAD_TIMEOUT_S)
        data = b""
        while b"\r\n\r\n" not in data:
            if len(data) > MAX_HEAD_BYTES:
                return None
            chunk = conn.recv(4096)
            if not chunk:
                return None
            data += chunk
        return data

    def _relay(self, client: socket.socket, up: socket.socket) -> None:
        def pipe(src: socket.socket, dst: socket.socket) -> None:
            try:
                while chunk := src.recv(65536):
                    dst.sendall(chunk)
            except OSError:
                pass
            finally:
                for s in (src, dst):
                    try:
                        s.shutdown(socket.SHUT_RDWR)
                    except OSError:
                        pass

        back = threading.Thread(target=pipe, args=(up, client), daemon=True)
        back.start()
        pipe(client, up)
        back.join(5.0)

    def close(self) -> None:
        self._closed.set()
        self._sock.close()
        self._thread.join(2.0)
