"""The coordinator's HTTP side on 127.0.0.1: ``/metrics``, ``/status.json``, ``/trends.json``,
``/fleet.json`` (every shard's summary), ``/healthz``, ``/readyz`` and the operator dashboard
(static HTML + JS polling the JSON).

The handlers only read what the daemon's loop last refreshed, so a slow scrape never blocks the
coordinator. Strangers cannot exhaust the process: every socket has a read timeout, a request
gets a total deadline after which the reaper shuts its socket, at most ``max_connections`` are
served at once (more are answered 503 and closed at once, without a thread), and the listen
backlog is large enough that a burst of scrapes waits instead of being refused.
"""

from __future__ import annotations

import contextlib
import errno
import json
import socket
import threading
import time
from collections.abc import Callable
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from urllib.parse import urlsplit

MAX_CONNECTIONS = 64  # served at once; each costs a thread and an fd
SOCKET_TIMEOUT_S = 5.0  # per read or write
REQUEST_DEADLINE_S = 10.0  # a whole request, however slowly it trickles in
LISTEN_BACKLOG = 1024
ALLOWED = "GET, HEAD"
BUSY = b"HTTP/1.1 503 Service Unavailable\r\nContent-Length: 0\r\nConnection: close\r\n\r\n"

_STATIC = {
    "/": ("dashboard.html", "text/html; charset=utf-8"),
    "/index.html": ("dashboard.html", "text/html; charset=utf-8"),
    "/dashboard.js": ("dashboard.js", "text/javascript; charset=utf-8"),
    "/dashboard.css": ("dashboard.css", "text/css; charset=utf-8"),
}


def _static(name: str) -> bytes:
    return resources.files("fleetcal.fleet").joinpath("web", name).read_bytes()


class BoundedHTTPServer(ThreadingHTTPServer):
    """A threading server that caps its connections and reaps the ones past their deadline."""

    daemon_threads = True
    request_queue_size = LISTEN_BACKLOG
    allow_reuse_address = True  # a restart binds while the last run's sockets are in TIME-WAIT

    def __init__(
        self,
        addr: tuple[str, int],
        handler: type[BaseHTTPRequestHandler],
        max_connections: int = MAX_CONNECTIONS,
        deadline_s: float = REQUEST_DEADLINE_S,
    ) -> None:
        self.max_connections, self.deadline_s = int(max_connections), float(deadline_s)
        self._active: dict[socket.socket, float] = {}
        self._lock = threading.Lock()
        self.refused = self.reaped = self.errors = 0
        super().__init__(addr, handler)

    def get_request(self) -> tuple[socket.socket, object]:
        try:
            return super().get_request()
        except OSError as exc:  # out of fds: back off instead of spinning on a readable socket
            if exc.errno in (errno.EMFILE, errno.ENFILE, errno.ENOBUFS, errno.ENOMEM):
                time.sleep(0.05)
            raise

    def process_request(self, request: socket.socket, client_address: object) -> None:
        with self._lock:
            full = len(self._active) >= self.max_connections
            if not full:
                self._active[request] = time.monotonic()
        if full:
            self.refused += 1
            with contextlib.suppress(OSError):
                request.setblocking(False)
                request.send(BUSY)
            self.shutdown_request(request)
            return
        try:
            super().process_request(request, client_address)
        except Exception:  # no thread could be started: give the slot and the fd back
            self.shutdown_request(request)
            raise

    def shutdown_request(self, request: socket.socket) -> None:  # type: ignore[override]
        with self._lock:
            self._active.pop(request, None)
        super().shutdown_request(request)

    def service_actions(self) -> None:
        """Called by serve_forever every poll interval: end requests past their deadline."""
        now = time.monotonic()
        with self._lock:
            late = [s for s, t0 in self._active.items() if now - t0 > self.deadline_s]
        for s in late:
            self.reaped += 1
            with contextlib.suppress(OSError):
                s.shutdown(socket.SHUT_RDWR)  # the handler's read returns, its thread ends

    def handle_error(self, request: object, client_address: object) -> None:
        """A client that hangs up or times out is normal here: no traceback on stderr."""
        self.errors += 1

    @property
    def active(self) -> int:
        with self._lock:
            return len(self._active)


def _health_default() -> dict:
    return {"live": True, "ready": True}


class StatusServer:
    """Serve the daemon's latest snapshot; every getter must be cheap and thread-safe to call.

    ``get_health() -> {"live": bool, "ready": bool, ...}``: ``/healthz`` is 200 while the
    coordinator's loop is alive, ``/readyz`` is 200 once it serves (journal restored, zenoh
    open) and its loop is not stalled; 503 with the same JSON otherwise.
    """

    def __init__(
        self,
        port: int,
        get_status: Callable[[], dict],
        get_metrics: Callable[[], str],
        get_health: Callable[[], dict] = _health_default,
        get_trends: Callable[[], dict] = dict,
        get_fleet: Callable[[], dict] = dict,
        get_status_page: Callable[[str], bytes] | None = None,
        *,
        max_connections: int = MAX_CONNECTIONS,
        socket_timeout_s: float = SOCKET_TIMEOUT_S,
        deadline_s: float = REQUEST_DEADLINE_S,
    ) -> None:
        outer = self

        class Handler(BaseHTTPRequestHandler):
            timeout = socket_timeout_s  # StreamRequestHandler sets it on the socket
            protocol_version = "HTTP/1.0"  # one request per connection: no idle keep-alives

            def do_GET(self) -> None:
                self._answer(send_body=True)

            def do_HEAD(self) -> None:
                self._answer(send_body=False)

            def _not_allowed(self) -> None:
                """Every page is read-only: 405 with the methods it does allow."""
                self.send_response(405)
                self.send_header("Allow", ALLOWED)
                self.send_header("Content-Length", "0")
                self.end_headers()

            def __getattr__(self, name: str) -> Callable[[], None]:
                """http.server looks up ``do_<METHOD>`` and answers 501 where there is none:
                every method but GET and HEAD (POST, TRACE, CONNECT, an invented one) gets
                405 with ``Allow`` here instead."""
                if name.startswith("do_"):
                    return self._not_allowed
                raise AttributeError(name)

            def _answer(self, send_body: bool) -> None:
                url = urlsplit(self.path)
                path = url.path
                status = 200
                if path == "/metrics":
                    body, ctype = outer.get_metrics().encode(), METRICS_CONTENT_TYPE
                elif path == "/status.json" and url.query and get_status_page is not None:
                    # ?offset=N&limit=M: the zenoh status query's pages (';' there)
                    body, ctype = get_status_page(url.query.replace("&", ";")), "application/json"
                    status = 400 if body.startswith(b'{"ok": false') else 200  # a refused page
                elif path == "/status.json":
                    body, ctype = json.dumps(outer.get_status()).encode(), "application/json"
                elif path == "/trends.json":
                    body, ctype = json.dumps(outer.get_trends()).encode(), "application/json"
                elif path == "/fleet.json":
                    body, ctype = json.dumps(outer.get_fleet()).encode(), "application/json"
                elif path in ("/healthz", "/readyz"):
                    h = outer.get_health()
                    ok = bool(h.get("live" if path == "/healthz" else "ready"))
                    status, ctype = (200 if ok else 503), "application/json"
                    body = json.dumps(h).encode()
                elif path in _STATIC:
                    name, ctype = _STATIC[path]
                    body = _static(name)
                else:
                    self.send_error(404)
                    return
                self.send_response(status)
                self.send_header("Content-Type", ctype)
                self.send_header("Content-Length", str(len(body)))
                self.send_header("Cache-Control", "no-store")
                self.end_headers()
                if send_body:  # HEAD: the same headers, no body
                    self.wfile.write(body)

            def log_message(self, *_args: object) -> None:  # keep stderr for JSON logs
                return

        self.get_status, self.get_metrics = get_status, get_metrics
        self.get_health, self.get_trends, self.get_fleet = get_health, get_trends, get_fleet
        self.server = BoundedHTTPServer(("127.0.0.1", port), Handler, max_connections, deadline_s)
        self.port = self.server.server_address[1]
        self._thread = threading.Thread(
            target=self.server.serve_forever, kwargs={"poll_interval": 0.25}, daemon=True
        )

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self.server.shutdown()
        self.server.server_close()


METRICS_CONTENT_TYPE = "text/plain; version=0.0.4; charset=utf-8"
