"""Hostile payloads found by an attack run: each one is a counted rejection, never a crash."""

from __future__ import annotations

import json

import pytest

from fleetcal.fleet import codec
from fleetcal.fleet.codec import CodecError
from fleetcal.fleet.rejections import ReportLimiter, clip


def good(**kw) -> dict:
    d = {
        "schema": codec.SCHEMA_TELEMETRY,
        "cell": "c1",
        "robot_id": "r1",
        "sim_time_s": 1.0,
        "seq": 1,
        "error_ewma_m": 1e-4,
        "residual_rms_m": 1e-4,
        "temperature_k": 296.0,
        "payload_kg": 0.0,
        "state": "producing",
        "time_since_calibration_s": 1.0,
        "sent_at": 1.0,
    }
    d.update(kw)
    return d


def reason_of(fn, *args) -> str:
    with pytest.raises(CodecError) as err:
        fn(*args)
    return err.value.reason


@pytest.mark.parametrize(
    ("raw", "reason"),
    [
        (b"[" * 1000 + b"]" * 1000, "malformed"),  # RecursionError in the JSON scanner
        (json.dumps(good()).replace('"sim_time_s": 1.0', '"sim_time_s": 1' + "0" * 400), "range"),
        (json.dumps(good()).replace('"sent_at": 1.0', '"sent_at": 1' + "0" * 400), "malformed"),
        (json.dumps(good()).replace('"sent_at": 1.0', '"sent_at": 1e400'), "malformed"),
        (json.dumps(good()).replace('"seq": 1', '"seq": ' + "9" * 30), "range"),
        (json.dumps(good()).replace('"seq": 1', '"seq": ' + "9" * 5000), "oversized"),
        (b"\xff\xfe\x00garbage", "malformed"),
        (json.dumps(good(seq=True)), "range"),
        (json.dumps(good(last_cmd_id="x", last_cmd_status="done")), "malformed"),
    ],
)
def test_hostile_records_are_rejections(raw, reason):
    assert reason_of(codec.decode_telemetry, raw, "c1", "r1") == reason


@pytest.mark.parametrize("depth", [1000, 100_000])
def test_deep_nesting_in_a_batch_is_malformed(depth):
    for raw in (b"[" * depth + b"]" * depth, b'{"a":' * depth + b"1" + b"}" * depth):
        assert reason_of(codec.decode_batch, raw, "c1") in ("malformed", "oversized")
    assert reason_of(codec.decode_batch, b"[" * 2000 + b"]" * 2000, "c1") == "malformed"


@pytest.mark.parametrize("cell", ["*", "**", "coordinator", "cmd", "ü", "%2e%2e", "x" * 1000, ""])
def test_cell_chunk_of_the_key_must_be_a_plain_name(cell):
    raw = json.dumps(good(cell=cell))
    assert reason_of(codec.decode_telemetry, raw, cell, "r1") == "key"
    batch = json.dumps({"schema": codec.SCHEMA_BATCH, "cell": cell, "records": []})
    assert reason_of(codec.decode_batch, batch, cell) == "key"


def test_one_bad_record_drops_only_itself():
    recs = [good(robot_id=f"r{i}") for i in range(4)]
    for r in recs:
        del r["schema"], r["cell"]
    raw = json.dumps({"schema": codec.SCHEMA_BATCH, "cell": "c1", "records": recs})
    raw = raw.replace('"sim_time_s": 1.0', '"sim_time_s": 1' + "0" * 400, 1)
    raw = raw.replace('"robot_id": "r2"', '"robot_id": "**"')
    out = codec.decode_batch(raw, "c1")
    assert [r.robot_id for r in out.records] == ["r1", "r3"]
    assert out.rejected == {"range": 1, "malformed": 1}
    other = json.dumps(
        {"schema": codec.SCHEMA_BATCH, "cell": "c1", "records": [{**recs[1], "cell": "c9"}]}
    )
    assert codec.decode_batch(other, "c1").rejected == {"identity": 1}


def cmd(**kw) -> bytes:
    d = {
        "schema": codec.SCHEMA_COMMAND,
        "cmd_id": "r3-1",
        "robot_id": "r3",
        "cell": "c3",
        "action": "recalibrate",
        "reason": "limit",
        "severity": 1.5,
        "attempt": 1,
        "issued_at": 1.0,
    }
    d.update(kw)
    return json.dumps(d).encode()


@pytest.mark.parametrize(
    "raw",
    [
        cmd().replace(b'"attempt": 1,', b'"attempt": 1e400,'),
        cmd(attempt=1.5),
        cmd(attempt=10**9),
        cmd(attempt=True),
        cmd(severity="high"),
        cmd(severity=[1]),
        cmd(cmd_id="boom"),
        cmd(cmd_id=["r3-1"]),
        cmd(robot_id="**"),
        cmd(cell="coordinator"),
        cmd(action="self-destruct"),
        cmd(reason={"a": 1}),
        cmd().replace(b'"issued_at": 1.0', b'"issued_at": 1' + b"0" * 400),
    ],
)
def test_poisoned_commands_are_codec_errors(raw):
    with pytest.raises(CodecError):
        codec.decode_command(raw)


def test_good_command_still_decodes():
    c = codec.decode_command(cmd())
    assert (c.cmd_id, c.attempt, c.severity) == ("r3-1", 1, 1.5)


def test_acks_need_a_command_id_and_a_finite_time():
    base = {"schema": codec.SCHEMA_ACK, "cmd_id": "r1-1", "robot_id": "r1", "status": "done"}
    assert codec.decode_ack(json.dumps(base), "r1").status == "done"
    for bad in ({"cmd_id": "x"}, {"sent_at": "now"}, {"robot_id": "*"}):
        with pytest.raises(CodecError):
            codec.decode_ack(json.dumps({**base, **bad}), "r1")
    raw = json.dumps(base).replace("}", ', "sent_at": 1e400}')
    with pytest.raises(CodecError):
        codec.decode_ack(raw, "r1")


def test_limiter_logs_the_first_of_each_reason_then_once_per_interval():
    lim = ReportLimiter(interval_s=10.0)
    assert lim.offer("range", 0.0) == 0  # the first one, at once
    assert lim.offer("range", 1.0) is None
    assert lim.offer("key", 1.0) == 0  # another reason is not held back
    assert lim.offer("range", 2.0, n=5) is None
    assert lim.offer("range", 10.5) == 6  # the line carries what was suppressed
    assert lim.offer("range", 11.0) is None


def test_echoed_text_is_bounded():
    out = clip("x" * 1_000_000)
    assert len(out) < 200 and out.endswith("(+999880 chars)")
    assert clip("\x00ü\n") == "\\x00\\xfc\\n"
