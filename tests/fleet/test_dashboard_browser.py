"""The operator dashboard in a real headless Chromium while robots stream: the robots appear
with the states the coordinator holds, the queue says why a robot waits, the offline robot is
explained; a screenshot lands in the test's tmp dir."""

from __future__ import annotations

import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import pytest
from fleet_procs import wait_for

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
pytestmark = [
    pytest.mark.network,
    pytest.mark.timeout(180),
    pytest.mark.skipif(CHROMIUM is None, reason="no chromium (.ci/run installs Debian's)"),
]


def chromium(url: str, tmp: Path, *args: str) -> subprocess.CompletedProcess:
    """Headless Chromium with a fresh profile and nothing phoning home."""
    cmd = [
        CHROMIUM,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--no-first-run",
        f"--user-data-dir={tmp / 'chromium-profile'}",
        "--virtual-time-budget=6000",  # let the page's polling run before dumping
        *args,
        url,
    ]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=90, check=True)


class Rows(HTMLParser):
    """data-* attributes of the rows of each table (by table id) and the offline list."""

    def __init__(self) -> None:
        super().__init__()
        self.section: str | None = None
        self.rows: dict[str, list[dict]] = {}

    def handle_starttag(self, tag: str, attrs: list) -> None:
        a = dict(attrs)
        if tag in ("table", "ul") and "id" in a:
            self.section = a["id"]
        elif tag in ("tr", "li") and self.section and any(k.startswith("data-") for k in a):
            self.rows.setdefault(self.section, []).append(a)


def test_dashboard_shows_states_queue_and_offline_in_chromium(coordinator, sims, tmp_path):
    coord = coordinator({"site": "dash", "stale_after_s": 2.0, "scheduler": {"k_per_cell": 1}})
    common = {"endpoint": coord.endpoint, "site": "dash", "limit_m": 0.5e-3, "rate_hz": 10}
    cell = sims(
        "cell",
        {
            **common,
            "cells": {"c1": ["r1", "r2", "r3"]},
            "robots": {
                "r1": {"step_at_s": 0.2, "step_m": 1.2e-3},  # worst: calibrates first
                "r2": {"step_at_s": 0.2, "step_m": 0.9e-3},  # waits for the cell's only slot
            },
            "duration_s": 90.0,
            "calib_s": 90.0,
        },
    )
    dying = sims("dying", {**common, "cells": {"c2": ["r9"]}, "duration_s": 90.0})
    wait_for(lambda: "r9" in coord.status()["robots"], 20, 0.2, "r9 seen")
    dying.kill()

    def settled():
        st = coord.status()
        r = st["robots"]
        ok = (
            r.get("r1", {}).get("state") == "calibrating"
            and r.get("r9", {}).get("state") == "offline"
            and any(w["robot"] == "r2" for w in st.get("waiting", []))
        )
        return st if ok else None

    st = wait_for(settled, 30, 0.3, "r1 calibrating, r2 waiting, r9 offline")
    url = f"http://127.0.0.1:{coord.http_port}/"
    dom = chromium(url, tmp_path, "--dump-dom").stdout
    parsed = Rows()
    parsed.feed(dom)
    states = {r["data-robot"]: r["data-state"] for r in parsed.rows.get("robots", [])}
    assert states == {"r1": "calibrating", "r2": "producing", "r3": "producing", "r9": "offline"}
    assert {r["data-robot"]: r["data-blocked"] for r in parsed.rows["queue"]} == {
        "r2": "k_per_cell"
    }
    assert [r["data-cmd"] for r in parsed.rows["inflight"]] == [st["inflight"][0]["cmd_id"]]
    assert [r["data-robot"] for r in parsed.rows["offline"]] == ["r9"]
    assert "cell c1 full (1 at once): held by r1" in dom
    assert "liveliness token went away" in dom
    shot = tmp_path / "dashboard.png"
    chromium(url, tmp_path, f"--screenshot={shot}", "--window-size=1400,1100")
    assert shot.stat().st_size > 20_000
    print(f"dashboard screenshot: {shot}")
    assert cell.proc.poll() is None  # the run was still streaming
    cell.kill()
