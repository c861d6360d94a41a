"""Codec round trips and every rejection reason the daemon counts."""

import json

import pytest

from fleetcal.fleet import codec
from fleetcal.fleet.codec import Ack, CodecError, Command, Telemetry


def rec(**kw) -> Telemetry:
    base = dict(
        robot_id="r1",
        sim_time_s=12.5,
        seq=7,
        error_ewma_m=3.2e-4,
        residual_rms_m=2e-4,
        temperature_k=296.0,
        payload_kg=2.5,
        state="producing",
        time_since_calibration_s=60.0,
        cell="c1",
        sent_at=1.5,
    )
    base.update(kw)
    return Telemetry(**base)


def test_telemetry_round_trip():
    r = rec()
    data = codec.encode_telemetry(r)
    assert json.loads(data)["schema"] == codec.SCHEMA_TELEMETRY
    assert codec.decode_telemetry(data, "c1", "r1") == r


def test_batch_round_trip_and_per_record_rejection():
    recs = [rec(robot_id=f"r{i}", seq=i) for i in range(5)]
    data = codec.encode_batch("c1", recs)
    out = codec.decode_batch(data, "c1")
    assert out.records == recs and out.rejected == {}
    obj = json.loads(data)
    obj["records"][1]["error_ewma_m"] = 5.0  # 5 m error: out of range
    obj["records"][2]["robot_id"] = "a/b"  # would break key expressions
    obj["records"][3] = "junk"
    out = codec.decode_batch(json.dumps(obj), "c1")
    assert [r.robot_id for r in out.records] == ["r0", "r4"]
    assert out.rejected == {"range": 1, "malformed": 2}


@pytest.mark.parametrize(
    ("payload", "reason"),
    [
        (b"not json", "malformed"),
        (b"[1, 2]", "malformed"),
        (b"x" * (codec.MAX_RECORD_BYTES + 1), "oversized"),
        (json.dumps({"schema": "fleetcal.telemetry/99"}).encode(), "schema"),
    ],
)
def test_telemetry_rejections(payload, reason):
    with pytest.raises(CodecError) as ei:
        codec.decode_telemetry(payload, "c1", "r1")
    assert ei.value.reason == reason


@pytest.mark.parametrize(
    ("field", "value", "reason"),
    [
        ("error_ewma_m", -1e-3, "range"),
        ("temperature_k", 10.0, "range"),
        ("payload_kg", 1e6, "range"),
        ("seq", -1, "range"),
        ("seq", 1.5, "range"),
        ("state", "dancing", "range"),
        ("error_ewma_m", "big", "malformed"),
        ("error_ewma_m", True, "malformed"),
    ],
)
def test_field_rejections(field, value, reason):
    obj = json.loads(codec.encode_telemetry(rec()))
    obj[field] = value
    with pytest.raises(CodecError) as ei:
        codec.decode_telemetry(json.dumps(obj), "c1", "r1")
    assert ei.value.reason == reason


def test_nan_is_malformed():
    data = codec.encode_telemetry(rec()).replace(b"0.00032", b"NaN")
    with pytest.raises(CodecError) as ei:
        codec.decode_telemetry(data, "c1", "r1")
    assert ei.value.reason == "malformed"


def test_identity_on_wrong_key_rejected():
    data = codec.encode_telemetry(rec(robot_id="r2"))
    with pytest.raises(CodecError) as ei:
        codec.decode_telemetry(data, "c1", "r1")
    assert ei.value.reason == "identity"
    with pytest.raises(CodecError) as ei:
        codec.decode_telemetry(codec.encode_telemetry(rec()), "c9", "r1")
    assert ei.value.reason == "identity"
    with pytest.raises(CodecError) as ei:
        codec.decode_batch(codec.encode_batch("c2", [rec()]), "c1")
    assert ei.value.reason == "identity"


def test_command_and_ack_round_trip():
    c = Command("r1-3", "r1", "c1", "recalibrate", "cusum", 0.8, 2, 100.0)
    assert codec.decode_command(codec.encode_command(c)) == c
    a = Ack("r1-3", "r1", "done", 5.0)
    assert codec.decode_ack(codec.encode_ack(a), "r1") == a
    with pytest.raises(CodecError):
        codec.decode_ack(codec.encode_ack(a), "r2")
    bad = json.loads(codec.encode_command(c))
    bad["action"] = "self_destruct"
    with pytest.raises(CodecError):
        codec.decode_command(json.dumps(bad))
