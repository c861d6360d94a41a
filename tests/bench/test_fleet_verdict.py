"""A fleet size "holds" only on enough decisions: a p99 of one decision is its only latency,
and a coordinator that leaves scripted crossings undecided fails."""

from fleetcal.bench.fleet import MIN_DECISIONS, holds, holds_text, largest_text


def row(**kw) -> dict:
    base = {"lost": 0, "late_tick_fraction": 0.0, "p99_ms": 6.0, "decisions": 40, "crossings": 40}
    return {**base, **kw}


def test_enough_fast_decisions_hold():
    assert holds(row()) is True
    assert holds(row(decisions=MIN_DECISIONS)) is True


def test_a_size_scripting_too_few_crossings_is_not_judged():
    assert holds(row(decisions=1, crossings=1)) is None
    assert holds(row(decisions=4, crossings=4)) is None
    assert holds(row(decisions=1, crossings=None)) is None  # rows that predate the count
    assert holds_text(None, 1) == f"not judged (1 decisions < {MIN_DECISIONS})"


def test_undecided_crossings_fail():
    assert holds(row(decisions=0, p99_ms=None, crossings=10)) is False
    assert holds(row(decisions=3, crossings=100)) is False
    assert holds(row(decisions=0, p99_ms=None, crossings=2)) is False


def test_a_failure_is_a_failure_however_few_decisions():
    assert holds(row(decisions=1, crossings=1, p99_ms=250.0)) is False
    assert holds(row(decisions=1, crossings=1, lost=3)) is False
    assert holds(row(decisions=1, crossings=1, late_tick_fraction=0.2)) is False
    assert holds(row(p99_ms=100.0)) is False  # the target is strict


def test_the_summary_says_why_no_size_holds():
    judged_none = [{"holds": None}, {"holds": None}]
    assert largest_text(judged_none, None).startswith("none judged")
    assert largest_text([{"holds": None}, {"holds": False}], None) == "none of these sizes"
    assert largest_text([{"holds": True}], 100) == "100"
