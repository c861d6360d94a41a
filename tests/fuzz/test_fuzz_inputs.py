"""Property-based fuzzing of every parser that reads untrusted input: the telemetry, command and
ack codec, the scenario loader and the robot-file loader. Every outcome is a result or the
module's own clean error (CodecError; ConfigError, which the CLI prints on one line and exits
2 for), never another exception.

``make test`` runs ``FLEETCAL_FUZZ_EXAMPLES`` examples per property (default 40);
``make fuzz`` runs 100 000.
"""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fleetcal.cells.errors import ConfigError
from fleetcal.cells.robot import load_robot_file
from fleetcal.cells.scenario_loader import scenario_from_text
from fleetcal.fleet import codec
from fleetcal.fleet.codec import CodecError

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = int(os.environ.get("FLEETCAL_FUZZ_EXAMPLES", "40"))
FUZZ = settings(
    max_examples=EXAMPLES,
    deadline=None,
    suppress_health_check=list(HealthCheck),
    derandomize=EXAMPLES <= 1000,  # the bounded run in `make test` is reproducible
    database=None,
)
SCENARIO = (ROOT / "scenarios" / "multi_robot_cell.yaml").read_text()
ROBOT = (ROOT / "fleetcal" / "cells" / "robots" / "ur5.yaml").read_text()

#: values the attack run used, plus the usual suspects
HOSTILE_SCALARS = [
    "1e308",
    "-1e308",
    ".inf",
    "-.inf",
    ".nan",
    "0",
    "-1",
    "1e-320",
    "1" + "0" * 400,
    "9" * 5000,
    "1.5",
    "[[]]",
    "[1, 2, 3]",
    "{}",
    "null",
    "true",
    "'x'",
    "*",
    "**",
    "'" + "x" * 5000 + "'",
    "&a [1]",
    "*a",
    "[" * 600 + "]" * 600,
    "!!python/object:os.system",
    "2e29",
    "0x7fffffffffffffff",
    "'\u00fc'",
    "~",
]
JSON_VALUES = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(min_value=-(2**70), max_value=2**70)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=80),
    lambda inner: (
        st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=12), inner, max_size=5)
    ),
    max_leaves=20,
)
GOOD = {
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
}
COMMAND = {
    "schema": codec.SCHEMA_COMMAND,
    "cmd_id": "r1-1",
    "robot_id": "r1",
    "cell": "c1",
    "action": "recalibrate",
    "reason": "limit",
    "severity": 1.5,
    "attempt": 1,
    "issued_at": 1.0,
}


def _decode_all(raw: bytes) -> None:
    for fn in (
        lambda: codec.decode_telemetry(raw, "c1", "r1"),
        lambda: codec.decode_batch(raw, "c1"),
        lambda: codec.decode_command(raw),
        lambda: codec.decode_ack(raw, "r1"),
    ):
        with contextlib.suppress(CodecError):
            fn()


@FUZZ
@given(st.binary(max_size=3000))
def test_codec_random_bytes(raw):
    _decode_all(raw)


@FUZZ
@given(
    st.sampled_from([GOOD, COMMAND]),
    st.dictionaries(st.sampled_from([*GOOD, *COMMAND, "records", "x"]), JSON_VALUES, max_size=4),
    st.booleans(),
)
def test_codec_mutated_fields(base, changes, as_batch):
    obj = {**base, **changes}
    if as_batch:
        rec = {k: v for k, v in obj.items() if k not in ("schema", "cell")}
        obj = {"schema": codec.SCHEMA_BATCH, "cell": "c1", "records": [rec, GOOD]}
    raw = json.dumps(obj, allow_nan=True).encode()
    _decode_all(raw)
    if as_batch:
        try:
            out = codec.decode_batch(raw, "c1")
        except CodecError:
            return
        assert len(out.records) + sum(out.rejected.values()) == 2  # per-record verdicts


def _mutate_text(text: str, data: st.DataObject) -> str:
    lines = text.splitlines()
    for _ in range(data.draw(st.integers(1, 3))):
        i = data.draw(st.integers(0, len(lines) - 1))
        line = lines[i]
        op = data.draw(st.sampled_from(["value", "dup", "drop", "chars", "indent"]))
        if op == "value" and ":" in line:
            key = line.split(":", 1)[0]
            lines[i] = f"{key}: {data.draw(st.sampled_from(HOSTILE_SCALARS))}"
        elif op == "dup":
            lines.insert(i, line)
        elif op == "drop":
            del lines[i]
        elif op == "chars":
            j = data.draw(st.integers(0, len(line)))
            lines[i] = line[:j] + data.draw(st.text(max_size=6)) + line[j:]
        else:
            lines[i] = " " * data.draw(st.integers(0, 6)) + line.lstrip()
        if not lines:
            lines = [""]
    return "\n".join(lines) + "\n"


@FUZZ
@given(st.data())
def test_scenario_loader_mutations(data):
    text = _mutate_text(SCENARIO, data)
    try:
        scenario_from_text(text, ROOT / "scenarios" / "fuzz.yaml")
    except ConfigError as exc:
        assert len(str(exc)) < 1500


@FUZZ
@given(st.data())
def test_robot_loader_mutations(tmp_path_factory, data):
    text = _mutate_text(ROBOT, data)
    p = tmp_path_factory.mktemp("arm") / "arm.yaml"
    p.write_bytes(text.encode("utf-8", "surrogatepass"))
    try:
        load_robot_file(p)
    except ConfigError as exc:
        assert len(str(exc)) < 1500
