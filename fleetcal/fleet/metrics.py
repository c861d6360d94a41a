"""Prometheus exposition of the coordinator, through prometheus_client.

Every family has HELP and TYPE lines; reasons, kinds and statuses are labels, not parts of the
name; every known label value is exported as 0 from the start (a rate() over a series that
appears only at its first increment misses that increment); the decision latency is a histogram
in seconds; the process collector exports CPU, memory and fds. The per-robot error gauge is
bounded: at most ``max_robot_series`` robots (default 500), the earliest known, so a fleet that
grows (or a stranger inventing robot ids) cannot blow up the scraper's series count;
``fleetcal_robot_error_series_omitted`` says how many robots were left out. The text is built
in the daemon's loop thread (which owns the core), never in an HTTP thread.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping

from prometheus_client import CollectorRegistry, Histogram, ProcessCollector, generate_latest
from prometheus_client.core import CounterMetricFamily, GaugeMetricFamily, Metric
from prometheus_client.registry import Collector

MAX_ROBOT_SERIES = 500
LATENCY_BUCKETS_S = (
    *(0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0),
    *(10.0, 30.0, 60.0, 300.0, 600.0),
)

# core counter prefix -> (family, label, label values known from the start, help)
LABELLED: tuple[tuple[str, str, str, tuple[str, ...], str], ...] = (
    (
        "rejected_",
        "fleetcal_rejected",
        "reason",
        (
            *("malformed", "oversized", "schema", "range", "identity", "overload", "key"),
            *("seq_jump", "stale", "sim_time_jump"),
            *("admission_unknown", "admission_cap", "admission_rate"),
            *("ack_malformed", "ack_schema", "ack_range", "ack_identity"),
        ),
        "Inputs dropped, by reason: malformed (not JSON), oversized, schema (wrong or missing "
        "fields), range (a value outside its accepted range), identity (robot or cell differs "
        "from the key, or a robot id claimed from a second cell), overload (the loop's queue "
        "was full), key (not a plain fleet key), seq_jump (a robot's seq jumped too far), "
        "stale (a duplicate or late record: seq not above the robot's last one), "
        "sim_time_jump (sim time implausibly far ahead of the robot's last), "
        "admission_* (an id the admission policy refused: unknown, over the cap, over the "
        "enrolment rate per second or per message); ack_* are the same checks on acks.",
    ),
    (
        "side_errors_",
        "fleetcal_side_errors",
        "service",
        ("loop", "watchdog", "tick", "status", "snapshot", "publish", "http", "fleet"),
        "Exceptions of the loop's side services (the loop keeps serving): loop, watchdog, tick, "
        "status snapshot, journal snapshot, publish, HTTP start, fleet (the dashboard's "
        "query of every shard).",
    ),
    (
        "decisions_",
        "fleetcal_decisions",
        "kind",
        ("issue", "resend", "expire", "timeout"),
        "Scheduler decisions journaled and applied, by kind: issue (a new command), resend "
        "(same id, no ack yet), expire (no ack after max_attempts), timeout (accepted but "
        "not done within calibration_timeout_s).",
    ),
    (
        "acks_",
        "fleetcal_acks",
        "status",
        ("accepted", "done", "rejected", "ignored"),
        "Command acknowledgements from robots, by status; ignored: for no command in flight "
        "(a duplicate, a late one or a foreign robot's).",
    ),
    (
        "offline_",
        "fleetcal_offline_events",
        "why",
        ("liveliness", "stale"),
        "Robots marked offline, by cause: liveliness (its zenoh token went away) or stale "
        "(no telemetry for stale_after_s).",
    ),
    (
        "queued_",
        "fleetcal_queued",
        "source",
        ("live", "order"),
        "Items queued for the loop by zenoh callbacks: live (liveliness changes), order "
        "(operator abort/resume).",
    ),
)

PLAIN_COUNTERS = {
    "records_ingested": "Telemetry records accepted (single and batched).",
    "records_out_of_order": "Records whose seq was not above the robot's last one (dropped, "
    "as rejected reason stale).",
    "robot_restarts": "Robots seen starting a new session (seq 0, or a lower seq after being "
    "offline): seq and charts start again.",
    "robots_evicted": "Robots forgotten at the admission cap: seen briefly, then silent.",
    "robots_undeclared": "Robots restored from the journal but no longer declared (or declared "
    "in another cell) in the fleet: forgotten at start-up.",
    "records_missing": "Gaps in robots' seq numbers: records published but never received.",
    "records_before_done": "Records a robot sent before its last done or rejected ack, "
    "arriving after it: applied to its state, kept off its charts.",
    "constraint_violations": "Distinct k-per-cell or overlap violations seen in the states the "
    "robots report (must stay 0).",
    "internal_errors": "Inputs that raised an unexpected exception in the loop (a bug).",
    "http_refused": "HTTP connections answered 503 and closed: the connection cap was reached.",
    "http_reaped": "HTTP connections shut by the server after the request deadline.",
    "http_errors": "HTTP requests whose handler raised (a client hanging up mid-reply, say).",
}
GAUGE_HELP = {
    "robots_known": "Robots the coordinator has heard of.",
    "robots_online": "Robots online (token present and telemetry fresh).",
    "robots_calibrating": "Robots holding a calibration slot.",
    "requests_pending": "Recalibration requests waiting for a slot.",
    "commands_inflight": "Commands sent and not yet finished.",
    "queue_depth": "Items waiting for the loop: its callback queue, plus what its last turn took "
    "from inputs it left unemptied at the per-input cap (0 while it keeps up).",
    "drained_last_turn": "Items (telemetry, acks, callbacks) the loop's last turn took: "
    "throughput, not backlog.",
    "journal_entries": "Journal entries since the last snapshot.",
    "restored_entries": "Journal entries replayed at the last start.",
    "http_connections_active": "HTTP connections being served now (at most the cap).",
    "cusum_h": "CUSUM decision interval h (standardised units) from the false-alarm budget.",
    "ewma_L": "EWMA control limit width L (standardised units) from the false-alarm budget.",
    "arl0_samples": "In-control average run length per robot the chart limits are designed for.",
}
SKIP_GAUGES = {"decision_p50_ms", "decision_p99_ms", "process_cpu_seconds"}  # better forms below


class _CoreCollector(Collector):
    def __init__(
        self,
        counters: Callable[[], Mapping[str, float]],
        gauges: Callable[[], Mapping[str, float]],
        robots: Callable[[], Iterable[tuple[str, str, float | None, bool]]],
        limit_m: float,
        max_robot_series: int,
    ) -> None:
        self._counters, self._gauges, self._robots = counters, gauges, robots
        self.limit_m, self.max_robot_series = limit_m, max_robot_series

    def collect(self) -> Iterable[Metric]:
        counters = dict(self._counters())
        for prefix, name, label, known, help_ in LABELLED:
            fam = CounterMetricFamily(name, help_, labels=[label])
            values = dict.fromkeys(known, 0.0)
            for key in [k for k in counters if k.startswith(prefix)]:
                values[key[len(prefix) :]] = float(counters.pop(key))
            for value, n in sorted(values.items()):
                fam.add_metric([value], n)
            yield fam
        gauges = dict(self._gauges())
        for key in ("restored_entries",):
            if key in counters:
                gauges[key] = counters.pop(key)
        for key in sorted(set(PLAIN_COUNTERS) | set(counters)):
            help_ = PLAIN_COUNTERS.get(key, f"Coordinator counter {key} (see docs/fleet.md).")
            yield CounterMetricFamily(f"fleetcal_{key}", help_, value=float(counters.get(key, 0)))
        for key, value in sorted(gauges.items()):
            if key not in SKIP_GAUGES:
                help_ = GAUGE_HELP.get(key, f"Coordinator gauge {key} (see docs/fleet.md).")
                yield GaugeMetricFamily(f"fleetcal_{key}", help_, value=float(value))
        yield GaugeMetricFamily(
            "fleetcal_error_limit_meters",
            "The hard error limit (triggers.limit_mm) every robot's error is held against.",
            value=self.limit_m,
        )
        err = GaugeMetricFamily(
            "fleetcal_robot_error_meters",
            "A robot's reported error (EWMA of its calibration error, paper Eq. 9); at most "
            f"{self.max_robot_series} robots, the earliest known.",
            labels=["cell", "robot"],
        )
        online = GaugeMetricFamily(
            "fleetcal_robot_online",
            "1 if the robot is online, 0 if offline; the same robots as robot_error_meters.",
            labels=["cell", "robot"],
        )
        n = 0
        for robot, cell, error_m, is_online in self._robots():
            n += 1
            if n <= self.max_robot_series:
                if error_m is not None:  # None: not heard since a restart, no value to export
                    err.add_metric([cell, robot], error_m)
                online.add_metric([cell, robot], float(is_online))
        yield err
        yield online
        yield GaugeMetricFamily(
            "fleetcal_robot_error_series_omitted",
            "Robots left out of the per-robot series by the series bound.",
            value=float(max(0, n - self.max_robot_series)),
        )


class CoordinatorMetrics:
    """The coordinator's registry: core counters and gauges, latency histogram, process."""

    def __init__(
        self,
        counters: Callable[[], Mapping[str, float]],
        gauges: Callable[[], Mapping[str, float]],
        robots: Callable[[], Iterable[tuple[str, str, float | None, bool]]],
        limit_m: float,
        max_robot_series: int = MAX_ROBOT_SERIES,
    ) -> None:
        self.registry = CollectorRegistry(auto_describe=True)
        self.core = _CoreCollector(counters, gauges, robots, limit_m, max_robot_series)
        self.registry.register(self.core)
        self.latency = Histogram(
            "fleetcal_decision_latency_seconds",
            "Time inside the coordinator from the record that raised a recalibration request "
            "to the journaled command that serves it (includes waiting for a free slot).",
            buckets=LATENCY_BUCKETS_S,
            registry=self.registry,
        )
        ProcessCollector(registry=self.registry)

    def observe_latency(self, seconds: float) -> None:
        self.latency.observe(seconds)

    def text(self) -> str:
        return generate_latest(self.registry).decode()
