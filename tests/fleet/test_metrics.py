"""Prometheus exposition: parsed with prometheus_client's own parser, HELP and TYPE for every
family, labels instead of names, zero-initialised counters, a histogram in seconds, a bounded
per-robot gauge; and the same on a live coordinator."""

from __future__ import annotations

import json
import urllib.request

import pytest
from prometheus_client.parser import text_string_to_metric_families

from fleetcal.fleet.metrics import MAX_ROBOT_SERIES, CoordinatorMetrics


def _families(text: str) -> dict:
    fams = {f.name: f for f in text_string_to_metric_families(text)}
    lines = text.splitlines()
    for name, fam in fams.items():
        shown = f"{name}_total" if fam.type == "counter" else name  # text format 0.0.4
        assert fam.documentation, f"{name} has no HELP text"
        assert any(ln.startswith(f"# HELP {shown} ") for ln in lines), name
        assert any(ln == f"# TYPE {shown} {fam.type}" for ln in lines), name
        assert fam.type != "unknown", name
    return fams


def _value(fam, **labels) -> float:
    for s in fam.samples:
        if s.labels == labels and not s.name.endswith("_created"):
            return s.value
    raise AssertionError(f"{fam.name}{labels} missing")


def test_exposition_has_labels_zeroes_histogram_and_bounded_robots():
    robots = [(f"r{i}", f"c{i // 10}", 1e-4 * i, i % 2 == 0) for i in range(600)]
    m = CoordinatorMetrics(
        lambda: {"rejected_identity": 3, "decisions_issue": 2, "records_ingested": 10},
        lambda: {"robots_known": 600.0, "decision_p99_ms": 5.0},
        lambda: iter(robots),
        limit_m=5e-4,
    )
    m.observe_latency(0.003)
    m.observe_latency(0.2)
    fams = _families(m.text())
    rej = fams["fleetcal_rejected"]
    assert rej.type == "counter"
    assert _value(rej, reason="identity") == 3
    assert _value(rej, reason="malformed") == 0  # known reasons exist before their first hit
    assert _value(fams["fleetcal_decisions"], kind="issue") == 2
    assert _value(fams["fleetcal_decisions"], kind="expire") == 0
    assert _value(fams["fleetcal_acks"], status="done") == 0
    assert _value(fams["fleetcal_internal_errors"]) == 0
    assert _value(fams["fleetcal_records_ingested"]) == 10
    assert "fleetcal_decision_p99_ms" not in fams  # replaced by the histogram
    hist = fams["fleetcal_decision_latency_seconds"]
    assert hist.type == "histogram"
    buckets = {s.labels["le"]: s.value for s in hist.samples if s.name.endswith("_bucket")}
    assert buckets["0.0025"] == 0 and buckets["0.005"] == 1 and buckets["0.25"] == 2
    assert buckets["+Inf"] == 2
    err = fams["fleetcal_robot_error_meters"]
    assert len(err.samples) == MAX_ROBOT_SERIES
    assert _value(err, cell="c1", robot="r12") == pytest.approx(1.2e-3)
    assert _value(fams["fleetcal_robot_online"], cell="c1", robot="r13") == 0
    assert _value(fams["fleetcal_robot_error_series_omitted"]) == 100
    assert _value(fams["fleetcal_error_limit_meters"]) == 5e-4
    assert fams["process_cpu_seconds"].type == "counter"


@pytest.mark.network
@pytest.mark.timeout(60)
def test_live_coordinator_metrics_and_health(coordinator):
    coord = coordinator({"site": "prom"})
    base = f"http://127.0.0.1:{coord.http_port}"
    with urllib.request.urlopen(base + "/metrics", timeout=5) as r:
        assert r.headers["Content-Type"].startswith("text/plain; version=0.0.4")
        fams = _families(r.read().decode())
    for name in (
        "fleetcal_rejected",
        "fleetcal_decisions",
        "fleetcal_acks",
        "fleetcal_offline_events",
        "fleetcal_decision_latency_seconds",
        "fleetcal_robots_online",
        "fleetcal_robot_error_meters",
        "fleetcal_http_refused",
        "process_cpu_seconds",
        "process_open_fds",
    ):
        assert name in fams, name
    assert _value(fams["fleetcal_rejected"], reason="schema") == 0
    for path in ("/healthz", "/readyz"):
        with urllib.request.urlopen(base + path, timeout=5) as r:
            assert r.status == 200 and json.loads(r.read())["live"] is True
    assert coord.stop() == 0
