"""A run's finished episodes, one JSON line each as they finish, so a run stopped by Ctrl-C,
a closed terminal or a killed job keeps them: `fleetcal run --resume` runs only the rest.

Every episode is seeded by (scenario seed, episode index) alone, and a calibrator's record
depends on its own row only, so a kept record stands for the one this run would make when
three things match: the world (the resolved scenario without its episode count, calibrator
list and output section; the robot tables as loaded; the code's sources and package versions;
whether a coordinator took part; the BLAS threads and the processor type),
the row (its name and identity, a checkpoint by its bytes) and an episode index this run has.
Lines are only ever appended while a run goes: a run that uses none of them loses none of
them. Each record carries its own checksum, so an edited or damaged one is refused rather than
tabled. The file stays beside results.json once that is written, compacted to one line per
usable record (the last of each; torn, damaged and foreign lines dropped): a later `--resume`
with more episodes, another calibrator subset, or the run that a smaller one replaced, reuses
what it holds. It keeps the records of every world it has seen (each code version is one):
delete it to start clean. A run holds an exclusive lock on it while it goes.
"""

from __future__ import annotations

import dataclasses
import fcntl
import functools
import hashlib
import json
import os
import platform
from pathlib import Path
from typing import IO, Any

import numpy as np

from fleetcal.cells.errors import ConfigError
from fleetcal.cells.scenario_loader import LoadedScenario
from fleetcal.cells.scenario_schema import CalibratorEntry
from fleetcal.experiments.engine import blas_caps
from fleetcal.experiments.provenance import package_versions
from fleetcal.experiments.suite import row_identity

JOURNAL_FILE = "episodes.partial.jsonl"
JOURNAL_SCHEMA = "fleetcal.run-episode/2"
LINE_KEYS = frozenset({"schema", "world", "row", "sha256", "record"})
#: scenario fields that change no episode's record
NOT_IN_WORLD = ("episodes", "calibrators", "output", "description", "tags")


def _sha(data: bytes | str) -> str:
    raw = data.encode() if isinstance(data, str) else data
    return hashlib.sha256(raw).hexdigest()[:24]


@functools.cache
def code_digest() -> str:
    """The package's own sources: a tree edited after the interruption (a dirty checkout
    stays `-dirty` whatever the edit) is another code version."""
    h = hashlib.sha256()
    root = Path(__file__).resolve().parents[1]  # the fleetcal package
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:24]


def _robot_digest(robot: object) -> list[Any]:
    out: list[Any] = []
    for f in dataclasses.fields(robot):  # type: ignore[arg-type]
        v = getattr(robot, f.name)
        out.append(_sha(np.ascontiguousarray(v).tobytes()) if isinstance(v, np.ndarray) else v)
    return out


def world_identity(loaded: LoadedScenario, telemetry: bool = False) -> str:
    """What every kept record's world must share with this run's: also whether a coordinator
    took part (its orders change the records), the BLAS thread settings and the processor
    type (either can move the last bits)."""
    scenario = loaded.scenario.model_dump(mode="json", exclude=set(NOT_IN_WORLD))
    ident = {
        "scenario": scenario,
        "robots": [_robot_digest(r) for r in loaded.robots],  # a robot file's contents
        "code": code_digest(),
        "versions": package_versions(),
        "telemetry": telemetry,
        "blas": blas_caps(),
        "processor": [platform.machine(), platform.processor()],
    }
    return _sha(json.dumps(ident, sort_keys=True, default=repr))


def row_key(entry: CalibratorEntry) -> str:
    return _sha(json.dumps([entry.name, row_identity(entry)]))


def _record_sha(record: dict) -> str:
    return _sha(json.dumps(record, sort_keys=True))


def read_journal(
    path: Path, world: str, rows: dict[str, str], episodes: int
) -> tuple[dict[tuple[str, int], dict], int]:
    """(calibrator, episode) -> kept record, and how many records this run cannot use (another
    world, a row it does not run, an episode past its count). rows: calibrator name -> row_key.
    A line cut short (the run stopped mid-write) is skipped: its episode runs again."""
    kept: dict[tuple[str, int], dict] = {}
    other = 0
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return kept, other
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(path, "--resume", f"cannot read the journal: {exc}") from None
    for number, line in enumerate(text.splitlines(), 1):
        try:
            doc = json.loads(line)
        except json.JSONDecodeError:
            continue
        if (
            not isinstance(doc, dict)
            or not doc.keys() >= LINE_KEYS
            or doc["schema"] != JOURNAL_SCHEMA
            or not isinstance(doc["record"], dict)
        ):
            raise ConfigError(
                path, "", f"is not a journal of `fleetcal run` (each line {sorted(LINE_KEYS)}, "
                f"schema {JOURNAL_SCHEMA!r}): move it away or pick another --out", line=number,
            )  # fmt: skip
        rec = doc["record"]
        if doc["sha256"] != _record_sha(rec):
            raise ConfigError(
                path, "", "holds an edited or damaged episode record (its checksum differs): "
                "move the file away, or run without --resume", line=number,
            )  # fmt: skip
        name, episode = rec.get("calibrator"), rec.get("episode")
        usable = (
            doc["world"] == world
            and rows.get(name) == doc["row"]
            and isinstance(episode, int)
            and 0 <= episode < episodes
        )
        if not usable:
            other += 1
            continue
        kept[(name, episode)] = rec
    return kept, other


class RunJournal:
    """Appends each finished episode's record to out_dir/JOURNAL_FILE, flushed at once."""

    def __init__(
        self, out_dir: Path, world: str, rows: dict[str, str], resume: bool, episodes: int
    ) -> None:
        """rows: calibrator name -> row_key. resume: keep the usable records already there
        (self.kept; self.other counts the rest); without it nothing there is read, only
        counted (self.held), and nothing there is lost either."""
        self.path = Path(out_dir) / JOURNAL_FILE
        self.world, self.rows = world, rows
        self.kept: dict[tuple[str, int], dict] = {}
        self.held = self.other = self.written = 0
        self.compact_error: str | None = None
        if resume:
            self.kept, self.other = read_journal(self.path, world, rows, episodes)
        elif self.path.is_file():
            self.held = _lines(self.path)
        self._fh: IO[str] | None = None

    @property
    def saved(self) -> int:
        """Episode runs of this run the file holds: kept ones and those added since."""
        return len(self.kept) + self.written

    def open(self) -> None:
        """Open for appending, holding an exclusive lock while the run goes: a second run
        into the same --out is refused, not interleaved with this one's compaction."""
        try:
            torn = _ends_mid_line(self.path)
            self._fh = open(self.path, "a", encoding="utf-8")  # noqa: SIM115 (closed in close)
        except OSError as exc:
            raise ConfigError(self.path, "--out", f"cannot write the journal: {exc}") from None
        try:
            fcntl.flock(self._fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self.close()
            raise ConfigError(
                self.path, "--out", "another `fleetcal run` is writing this folder's journal; "
                "wait for it to end, or give another --out",
            ) from None  # fmt: skip
        if torn:  # a line cut by a kill: the next record starts a line of its own
            self._fh.write("\n")

    def add(self, record: dict[str, Any]) -> None:
        if self._fh is None:
            raise RuntimeError("open() the journal first")
        line = {
            "schema": JOURNAL_SCHEMA,
            "world": self.world,
            "row": self.rows[record["calibrator"]],
            "sha256": _record_sha(record),
            "record": record,
        }
        try:
            self._fh.write(json.dumps(line) + "\n")
            self._fh.flush()
        except OSError as exc:
            raise ConfigError(self.path, "--out", f"cannot write the journal: {exc}") from None
        self.written += 1

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def compact(self) -> int:
        """The run is written whole (results.json): keep one line per usable record (the
        last one of each world, row and episode); drop lines torn by a kill and lines no
        run of this code can use (another schema, a failed checksum, undecodable bytes), as
        the whole file went before the journal was kept. Returns the lines kept. Written
        beside and renamed over, under the run's lock: a kill leaves one file or the other,
        and a failure to write leaves the journal as it was (compact_error says why: a
        warning, not an error, since the results are written)."""
        try:
            raw = self.path.read_bytes()
        except OSError:
            self.close()
            return 0
        lines: dict[tuple, str] = {}
        for chunk in raw.splitlines():
            try:
                line = chunk.decode("utf-8")
                doc = json.loads(line)
                rec = doc["record"]
                key = (doc["world"], doc["row"], rec["calibrator"], rec["episode"])
                hash(key)
                usable = doc["schema"] == JOURNAL_SCHEMA and doc["sha256"] == _record_sha(rec)
            except (ValueError, TypeError, KeyError):  # torn, blank, or not a record
                continue
            if usable:
                lines.pop(key, None)
                lines[key] = line
        tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.tmp")
        try:
            tmp.write_text("".join(v + "\n" for v in lines.values()), encoding="utf-8")
            tmp.replace(self.path)
        except OSError as exc:
            tmp.unlink(missing_ok=True)
            self.compact_error = f"{self.path}: not compacted ({exc}); it stays as it was"
        finally:
            self.close()
        return len(lines)


def _ends_mid_line(path: Path) -> bool:
    """Whether the file's last byte is not a newline (an append was cut short)."""
    try:
        with open(path, "rb") as fh:
            fh.seek(0, 2)
            if fh.tell() == 0:
                return False
            fh.seek(-1, 2)
            return fh.read(1) != b"\n"
    except FileNotFoundError:
        return False


def _lines(path: Path) -> int:
    try:
        return sum(1 for line in path.read_text(encoding="utf-8").splitlines() if line.strip())
    except (OSError, UnicodeDecodeError):
        return 0
