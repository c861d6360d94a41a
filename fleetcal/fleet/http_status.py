"""Prometheus ``/metrics``, ``/status.json`` and a small HTML page on 127.0.0.1 (stdlib only).

The handlers only read a snapshot the daemon's loop refreshes, so a slow scrape never blocks
the coordinator.
"""

from __future__ import annotations

import html
import json
import threading
from collections.abc import Callable, Mapping
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer


def prometheus_text(counters: Mapping[str, float], gauges: Mapping[str, float]) -> str:
    """Prometheus exposition format, ``fleetcal_`` prefixed."""
    lines = []
    for name, val in sorted(counters.items()):
        lines += [f"# TYPE fleetcal_{name}_total counter", f"fleetcal_{name}_total {val}"]
    for name, val in sorted(gauges.items()):
        lines += [f"# TYPE fleetcal_{name} gauge", f"fleetcal_{name} {val}"]
    return "\n".join(lines) + "\n"


_COLORS = {"producing": "#dfd", "calibrating": "#ffd", "fault": "#fdd"}


def status_html(status: dict) -> str:
    rows = []
    for r, v in status.get("robots", {}).items():
        color = _COLORS.get(v["state"], "#ddd")
        rows.append(
            f"<tr style='background:{color}'><td>{html.escape(v['cell'])}</td>"
            f"<td>{html.escape(r)}</td><td>{html.escape(v['state'])}</td>"
            f"<td>{v['error_mm']:.3f}</td><td>{v['last_seen_s']:.1f}</td>"
            f"<td>{html.escape(str(v['pending'] or ''))}</td><td>{v['calibrations']}</td></tr>"
        )
    counters = "".join(
        f"<li>{html.escape(k)}: {v}</li>" for k, v in sorted(status.get("counters", {}).items())
    )
    return (
        "<!doctype html><html><head><meta charset='utf-8'><meta http-equiv='refresh' content='2'>"
        f"<title>fleetcal coordinator {html.escape(status.get('site', ''))}</title></head><body>"
        f"<h1>fleetcal coordinator: site {html.escape(status.get('site', ''))}</h1>"
        f"<p>{len(status.get('robots', {}))} robots, {len(status.get('inflight', []))} commands "
        f"in flight, {len(status.get('requests', []))} requests waiting</p>"
        "<table border=1 cellpadding=3><tr><th>cell</th><th>robot</th><th>state</th>"
        "<th>error mm</th><th>last seen s</th><th>pending</th><th>calibrations</th></tr>"
        + "".join(rows)
        + f"</table><h2>counters</h2><ul>{counters}</ul></body></html>"
    )


class StatusServer:
    """Serve the daemon's latest snapshot; ``get_status`` and ``get_metrics`` must be cheap."""

    def __init__(
        self, port: int, get_status: Callable[[], dict], get_metrics: Callable[[], str]
    ) -> None:
        outer = self

        class Handler(BaseHTTPRequestHandler):
            def do_GET(self) -> None:
                if self.path.startswith("/metrics"):
                    body, ctype = outer.get_metrics().encode(), "text/plain; version=0.0.4"
                elif self.path.startswith("/status.json"):
                    body, ctype = json.dumps(outer.get_status()).encode(), "application/json"
                elif self.path in ("/", "/index.html"):
                    body, ctype = status_html(outer.get_status()).encode(), "text/html"
                else:
                    self.send_error(404)
                    return
                self.send_response(200)
                self.send_header("Content-Type", ctype)
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

            def log_message(self, *_args: object) -> None:  # keep stderr for JSON logs
                return

        self.get_status, self.get_metrics = get_status, get_metrics
        self.server = ThreadingHTTPServer(("127.0.0.1", port), Handler)
        self.server.daemon_threads = True
        self.port = self.server.server_address[1]
        self._thread = threading.Thread(target=self.server.serve_forever, daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self.server.shutdown()
        self.server.server_close()
