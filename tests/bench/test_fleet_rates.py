"""The fleet benchmarks divide records by the span the robots published over: a robot that
publishes at t = 0, 1/rate, ... while t < T sends ceil(T x rate) records, one per period."""

from fleetcal.bench.fleet import publishing_span
from fleetcal.bench.fleet_shards import _row


def test_the_publishing_span_counts_one_period_per_record():
    assert publishing_span(5.0, 40.0) == (200.0, 5.0)
    ticks, span = publishing_span(5.01, 10.0)  # 51 records: t = 0, 0.1, ..., 5.0
    assert abs(ticks - 50.1) < 1e-9 and abs(span - 5.1) < 1e-9


def test_a_sharded_row_ingesting_every_record_reads_the_offered_rate():
    n, rate, total = 20, 10.0, 5.01  # the reported case: 1020 records over 5.01 s
    res = [{"published": 1020, "latencies_s": [0.01], "ticks_late": 0}]
    final = [{"counters": {"records_ingested": 1020}}]
    row = _row(n, 1, 1, rate, total, res, final, {}, None)
    assert row["ingested_per_s"] == 200.0 and row["offered_per_s"] == 200.0
