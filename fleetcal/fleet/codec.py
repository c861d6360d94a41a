"""Versioned JSON codec for fleet telemetry, commands and acks (pure: no I/O, no zenoh).

Every payload is a JSON object with a ``schema`` field ("fleetcal.<kind>/<major>") so any zenoh
client can read it and a coordinator can refuse what it does not understand. Decoding validates
types, ranges and size and raises :class:`CodecError` with a short ``reason`` the daemon counts.
Field names follow OPC 40010 (OPC UA Robotics) where it has one; see docs/fleet.md.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import asdict, dataclass, field

from fleetcal.fleet.keys import valid_name

SCHEMA_TELEMETRY = "fleetcal.telemetry/1"
SCHEMA_BATCH = "fleetcal.telemetry-batch/1"
SCHEMA_COMMAND = "fleetcal.cmd/1"
SCHEMA_ACK = "fleetcal.ack/1"

MAX_RECORD_BYTES = 2048
MAX_BATCH_BYTES = 1 << 20
MAX_BATCH_RECORDS = 4096
MAX_SEQ = 1 << 53
#: Longest integer literal kept as an integer: 2^53 has 16 digits. Longer ones parse as inf,
#: before Python builds (or refuses to build) a huge integer.
MAX_INT_DIGITS = 20
MAX_ATTEMPT = 1000
MAX_SEVERITY = 1e6  # limit severity is 1 + error/limit: 2001 at 1 m over 0.5 mm

STATES = ("producing", "calibrating", "fault", "offline")
ACTIONS = ("recalibrate", "abort", "resume")
ACK_STATUSES = ("accepted", "done", "rejected")
REASONS = ("", "limit", "cusum", "ewma", "payload_change", "maintenance", "operator")
#: A command id is ``<robot>-<n>``: the robot's name and a decimal counter.
_CMD_ID = re.compile(r"^[A-Za-z0-9_\-.]{1,64}-[0-9]{1,15}$")

#: field -> (low, high), inclusive; SI units, the suffix names the unit.
RANGES: dict[str, tuple[float, float]] = {
    "sim_time_s": (0.0, 1e10),
    "error_ewma_m": (0.0, 1.0),
    "residual_rms_m": (0.0, 1.0),
    "temperature_k": (173.15, 473.15),
    "payload_kg": (0.0, 2000.0),
    "time_since_calibration_s": (0.0, 1e10),
}


class CodecError(ValueError):
    """A payload that must be dropped; ``reason`` is one of: malformed, oversized, schema,
    range, identity, key (a key expression that is not a plain fleet key)."""

    def __init__(self, reason: str, detail: str = "") -> None:
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason = reason


@dataclass(frozen=True, slots=True)
class Telemetry:
    """One robot's state at one iteration.

    ``error_ewma_m`` is the robot's own estimate of its tool-point error (EWMA of the residual,
    paper Eq. 9); ``sent_at`` is the sender's wall clock (time.time()), used only to measure
    latency.
    """

    robot_id: str
    sim_time_s: float
    seq: int
    error_ewma_m: float
    residual_rms_m: float
    temperature_k: float
    payload_kg: float
    state: str = "producing"
    time_since_calibration_s: float = 0.0
    cell: str = ""
    sent_at: float = 0.0
    #: the last command this robot acted on and its last ack status, so a coordinator that
    #: restarts learns of calibrations finished while it was down ("" when none yet)
    last_cmd_id: str = ""
    last_cmd_status: str = ""


@dataclass(frozen=True, slots=True)
class Command:
    """A coordinator order; ``cmd_id`` is stable across re-sends so a robot acts on it once."""

    cmd_id: str
    robot_id: str
    cell: str
    action: str
    reason: str = ""
    severity: float = 0.0
    attempt: int = 1
    issued_at: float = 0.0


@dataclass(frozen=True, slots=True)
class Ack:
    cmd_id: str
    robot_id: str
    status: str
    sent_at: float = 0.0


@dataclass(slots=True)
class BatchResult:
    records: list[Telemetry] = field(default_factory=list)
    rejected: dict[str, int] = field(default_factory=dict)


def _reject_constant(name: str) -> float:
    raise CodecError("malformed", f"non-finite number {name}")


def _parse_int(text: str) -> int | float:
    """An over-long integer becomes inf, which every field check refuses, so one bad number
    costs its record, not the whole batch (and never Python's 4300-digit ValueError)."""
    return int(text) if len(text) <= MAX_INT_DIGITS else math.inf


def valid_cmd_id(cmd_id: object) -> bool:
    return type(cmd_id) is str and bool(_CMD_ID.match(cmd_id))


def _loads(data: bytes | str, limit: int) -> dict:
    if not isinstance(data, bytes | str):
        raise CodecError("malformed", "payload is not bytes")
    if len(data) > limit:
        raise CodecError("oversized", f"{len(data)} > {limit} bytes")
    try:
        obj = json.loads(
            data,
            parse_constant=_reject_constant,
            parse_int=_parse_int,  # floats like 1e400 parse as inf: refused per field
        )
    except CodecError:
        raise
    except RecursionError:  # [[[[...]]]]: the C scanner recurses once per level
        raise CodecError("malformed", "nesting too deep") from None
    except (ValueError, UnicodeDecodeError, TypeError) as exc:
        raise CodecError("malformed", str(exc)[:80]) from None
    if not isinstance(obj, dict):
        raise CodecError("malformed", "payload is not a JSON object")
    return obj


def _dumps(obj: dict) -> bytes:
    return json.dumps(obj, separators=(",", ":"), allow_nan=False).encode()


_NUMERIC = tuple((name, lo, hi) for name, (lo, hi) in RANGES.items())
#: a record's fields: each is validated to a bounded size, far below MAX_RECORD_BYTES
_FIELDS = frozenset(
    {*RANGES, "schema", "cell", "robot_id", "seq", "state", "sent_at"}
    | {"last_cmd_id", "last_cmd_status"}
)


def _check_record_size(r: dict) -> None:
    """A record inside a batch obeys the single record's size limit. Only extra fields can
    make it large, so only a record carrying some is measured (the hot path stays cheap);
    ``schema``, the one schema field not validated elsewhere, must be the record's own."""
    schema = r.get("schema")
    if schema is not None and schema != SCHEMA_TELEMETRY:
        raise CodecError("schema", f"record inside a batch is not {SCHEMA_TELEMETRY}")
    if r.keys() <= _FIELDS:
        return
    try:
        size = len(json.dumps(r, separators=(",", ":")))
    except (TypeError, ValueError, RecursionError):
        raise CodecError("malformed", "record cannot be measured") from None
    if size > MAX_RECORD_BYTES:
        raise CodecError("oversized", f"record of {size} > {MAX_RECORD_BYTES} bytes in a batch")


def _numbers(obj: dict) -> list[float]:
    """The range-checked numeric fields, in RANGES order (the hot path: kept flat)."""
    out = []
    for name, lo, hi in _NUMERIC:
        v = obj.get(name)
        t = type(v)
        if t is not float:
            if t is not int:  # bool, str, None, ... (bool is not int here: type() is exact)
                raise CodecError("malformed", f"{name} missing or not a number")
            v = float(v)
        if not lo <= v <= hi:  # NaN fails too
            raise CodecError("range", f"{name}={v} outside [{lo}, {hi}]")
        out.append(v)
    return out


def _record_from(obj: dict, cell: str) -> Telemetry:
    rid = obj.get("robot_id")
    if not valid_name(rid):
        raise CodecError("malformed", "robot_id missing or invalid")
    seq = obj.get("seq")
    if type(seq) is not int or not 0 <= seq < MAX_SEQ:
        raise CodecError("range", "seq must be an integer in [0, 2^53)")
    state = obj.get("state", "producing")
    if state not in STATES:
        raise CodecError("range", f"state {state!r} not one of {STATES}")
    sent = obj.get("sent_at", 0.0)
    if type(sent) not in (float, int) or not math.isfinite(sent):
        raise CodecError("malformed", "sent_at not a number")
    last_id = obj.get("last_cmd_id", "")
    last_status = obj.get("last_cmd_status", "")
    if (last_id or last_status) and (not valid_cmd_id(last_id) or last_status not in ACK_STATUSES):
        raise CodecError("malformed", "last_cmd_id or last_cmd_status invalid")
    t, err, res, temp, load, since = _numbers(obj)
    return Telemetry(
        robot_id=rid,
        sim_time_s=t,
        seq=seq,
        error_ewma_m=err,
        residual_rms_m=res,
        temperature_k=temp,
        payload_kg=load,
        state=state,
        time_since_calibration_s=since,
        cell=cell,
        sent_at=float(sent),
        last_cmd_id=last_id,
        last_cmd_status=last_status,
    )


def _record_dict(rec: Telemetry) -> dict:
    d = {  # spelled out: dataclasses.asdict is ~10x slower and this runs per record
        "robot_id": rec.robot_id,
        "sim_time_s": rec.sim_time_s,
        "seq": rec.seq,
        "error_ewma_m": rec.error_ewma_m,
        "residual_rms_m": rec.residual_rms_m,
        "temperature_k": rec.temperature_k,
        "payload_kg": rec.payload_kg,
        "state": rec.state,
        "time_since_calibration_s": rec.time_since_calibration_s,
        "sent_at": rec.sent_at,
    }
    if rec.last_cmd_id:
        d["last_cmd_id"], d["last_cmd_status"] = rec.last_cmd_id, rec.last_cmd_status
    return d


def encode_telemetry(rec: Telemetry) -> bytes:
    return _dumps({"schema": SCHEMA_TELEMETRY, "cell": rec.cell, **_record_dict(rec)})


def decode_telemetry(data: bytes | str, key_cell: str, key_robot: str) -> Telemetry:
    """Decode one record published on ``.../<key_cell>/<key_robot>/telemetry``.

    A record whose robot id or cell disagrees with its key is an identity claim on the wrong
    key and is rejected (reason ``identity``); a key whose cell or robot chunk is not a plain
    name (``*``, ``**``, ``coordinator``, 1000 characters, ...) is rejected (reason ``key``).
    """
    if not valid_name(key_cell) or not valid_name(key_robot):
        raise CodecError("key", "cell or robot chunk of the key is not a plain name")
    obj = _loads(data, MAX_RECORD_BYTES)
    if obj.get("schema") != SCHEMA_TELEMETRY:
        raise CodecError("schema", f"expected {SCHEMA_TELEMETRY}")
    rec = _record_from(obj, key_cell)
    if rec.robot_id != key_robot or obj.get("cell", key_cell) != key_cell:
        raise CodecError("identity", f"payload robot {rec.robot_id!r} on key of {key_robot!r}")
    return rec


def encode_batch(cell: str, records: list[Telemetry]) -> bytes:
    """Many robots of one cell in one sample: the coordinator pays per-sample costs once."""
    if len(records) > MAX_BATCH_RECORDS:
        raise ValueError(f"batch of {len(records)} > {MAX_BATCH_RECORDS} records")
    return _dumps(
        {"schema": SCHEMA_BATCH, "cell": cell, "records": [_record_dict(r) for r in records]}
    )


def decode_batch(data: bytes | str, key_cell: str) -> BatchResult:
    """Decode a per-cell batch; bad records are dropped one by one and counted by reason.

    A whole batch that is malformed, oversized, of another schema or for another cell raises.
    """
    if not valid_name(key_cell):
        raise CodecError("key", "cell chunk of the key is not a plain name")
    obj = _loads(data, MAX_BATCH_BYTES)
    if obj.get("schema") != SCHEMA_BATCH:
        raise CodecError("schema", f"expected {SCHEMA_BATCH}")
    if obj.get("cell") != key_cell:
        raise CodecError("identity", f"batch for cell {obj.get('cell')!r} on key of {key_cell!r}")
    recs = obj.get("records")
    if not isinstance(recs, list) or len(recs) > MAX_BATCH_RECORDS:
        raise CodecError("malformed", "records missing, not a list or too many")
    out = BatchResult()
    for r in recs:
        try:
            if not isinstance(r, dict):
                raise CodecError("malformed", "record is not an object")
            if r.get("cell", key_cell) != key_cell:
                raise CodecError("identity", "record of another cell inside a batch")
            _check_record_size(r)
            out.records.append(_record_from(r, key_cell))
        except CodecError as exc:
            out.rejected[exc.reason] = out.rejected.get(exc.reason, 0) + 1
    return out


def encode_command(cmd: Command) -> bytes:
    return _dumps({"schema": SCHEMA_COMMAND, **asdict(cmd)})


def _finite(obj: dict, name: str, default: float, lo: float, hi: float) -> float:
    v = obj.get(name, default)
    if type(v) not in (int, float) or not lo <= v <= hi:  # NaN fails too
        raise CodecError("range", f"{name} not a number in [{lo}, {hi}]")
    return float(v)


def decode_command(data: bytes | str) -> Command:
    """Decode a command strictly: exact types, bounded numbers, known actions and reasons. A
    robot's control loop runs this on whatever arrives on its key, so nothing may raise but
    :class:`CodecError`."""
    obj = _loads(data, MAX_RECORD_BYTES)
    if obj.get("schema") != SCHEMA_COMMAND:
        raise CodecError("schema", f"expected {SCHEMA_COMMAND}")
    cmd_id, rid, cell = obj.get("cmd_id"), obj.get("robot_id"), obj.get("cell")
    action, reason = obj.get("action"), obj.get("reason", "")
    if not valid_cmd_id(cmd_id) or not valid_name(rid) or not valid_name(cell):
        raise CodecError("malformed", "cmd_id, robot_id or cell invalid")
    if action not in ACTIONS:
        raise CodecError("range", f"action not one of {ACTIONS}")
    if reason not in REASONS:
        raise CodecError("range", f"reason not one of {REASONS}")
    attempt = obj.get("attempt", 1)
    if type(attempt) is not int or not 1 <= attempt <= MAX_ATTEMPT:
        raise CodecError("range", f"attempt not an integer in [1, {MAX_ATTEMPT}]")
    return Command(
        cmd_id=cmd_id,
        robot_id=rid,
        cell=cell,
        action=action,
        reason=reason,
        severity=_finite(obj, "severity", 0.0, 0.0, MAX_SEVERITY),
        attempt=attempt,
        issued_at=_finite(obj, "issued_at", 0.0, -1e12, 1e12),
    )


def encode_ack(ack: Ack) -> bytes:
    return _dumps({"schema": SCHEMA_ACK, **asdict(ack)})


def decode_ack(data: bytes | str, key_robot: str) -> Ack:
    obj = _loads(data, MAX_RECORD_BYTES)
    if obj.get("schema") != SCHEMA_ACK:
        raise CodecError("schema", f"expected {SCHEMA_ACK}")
    cmd_id, rid, status = obj.get("cmd_id"), obj.get("robot_id"), obj.get("status")
    if not valid_cmd_id(cmd_id) or not valid_name(rid):
        raise CodecError("malformed", "cmd_id or robot_id missing or invalid")
    if status not in ACK_STATUSES:
        raise CodecError("range", f"status {status!r} not one of {ACK_STATUSES}")
    if rid != key_robot:
        raise CodecError("identity", f"ack from {rid!r} on key of {key_robot!r}")
    sent = obj.get("sent_at", 0.0)
    if type(sent) not in (int, float) or not math.isfinite(sent):
        raise CodecError("malformed", "sent_at not a number")
    return Ack(cmd_id=cmd_id, robot_id=rid, status=status, sent_at=float(sent))
