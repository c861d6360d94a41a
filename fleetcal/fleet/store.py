"""SQLite (WAL) journal of the coordinator: every event and decision is written, in its own
committed transaction, before the coordinator acts on it.

State is event-sourced: a snapshot of the scheduler plus the journal entries after it. A
restart loads the snapshot and replays the tail, so a coordinator killed with SIGKILL comes back
with the same fleet state. WAL with ``synchronous=NORMAL`` survives a process crash (the
requirement); pass ``fsync=True`` for ``synchronous=FULL`` if power loss must be survived too.
A ``commands`` table keeps one row per command id for audits and the status page.

One coordinator per journal: :class:`Journal` holds an exclusive ``flock`` on ``<db>.lock``
(beside the file a symlinked ``<db>`` resolves to) for its lifetime (the kernel drops it when
the process dies, SIGKILL included), so a second coordinator on the same file refuses to start
instead of compacting away the first one's entries. A path that is not this journal (a
directory, a file of another format or schema, a place that cannot be written) raises
:class:`JournalError` before anything is written to it.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import sqlite3
import threading
from pathlib import Path

_SCHEMA = """
CREATE TABLE IF NOT EXISTS journal (
    seq INTEGER PRIMARY KEY AUTOINCREMENT,
    t REAL NOT NULL,
    kind TEXT NOT NULL,          -- 'event' | 'decision'
    body TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS snapshot (
    id INTEGER PRIMARY KEY CHECK (id = 1),
    upto INTEGER NOT NULL,
    body TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS owner (
    id INTEGER PRIMARY KEY CHECK (id = 1),
    shard TEXT NOT NULL          -- the coordinator's site, or site/group
);
CREATE TABLE IF NOT EXISTS commands (
    cmd_id TEXT PRIMARY KEY,
    robot TEXT NOT NULL,
    cell TEXT NOT NULL,
    action TEXT NOT NULL,
    reason TEXT NOT NULL,
    issued_at REAL NOT NULL,
    sends INTEGER NOT NULL DEFAULT 1,
    status TEXT NOT NULL,
    updated_at REAL NOT NULL
);
"""
#: table -> the columns this code reads and writes (an existing file must have them all)
_COLUMNS = {
    "journal": {"seq", "t", "kind", "body"},
    "snapshot": {"id", "upto", "body"},
    "owner": {"id", "shard"},
    "commands": {
        *("cmd_id", "robot", "cell", "action", "reason", "issued_at", "sends", "status"),
        "updated_at",
    },
}
_SQLITE_TABLES = {"sqlite_sequence", "sqlite_stat1"}  # SQLite's own bookkeeping


class JournalError(Exception):
    """The journal file cannot be used; ``path`` names it, ``message`` says what was expected."""

    def __init__(self, path: str, message: str) -> None:
        super().__init__(f"{path}: {message}")
        self.path, self.message = path, message


def lock_path(path: str) -> str:
    """The lock file of the journal at ``path``: beside the file the path resolves to, so a
    symlink to a journal (or a path through a symlinked folder) takes the same lock. A hard
    link is another name for the same file and is not detected: give each coordinator its own
    journal file."""
    return os.path.realpath(path) + ".lock"


def journal_files(path: str) -> tuple[str, ...]:
    """Every file a journal at `path` may leave: the database, SQLite's WAL and shared-memory
    files, and the coordinator's lock."""
    return (path, f"{path}-wal", f"{path}-shm", lock_path(path))


def _lock(path: str) -> tuple[int, bool]:
    """Take the exclusive lock on the journal's lock file and write our pid into it; return its
    fd and whether this call created the file."""
    lock = lock_path(path)
    try:
        try:
            fd, created = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o644), True
        except FileExistsError:
            fd, created = os.open(lock, os.O_RDWR), False
    except OSError as exc:
        raise JournalError(
            path, f"cannot create the lock file {lock}: {exc.strerror} (expected a writable folder)"
        ) from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
        os.close(fd)
        raise JournalError(
            path,
            f"journal in use by another coordinator (pid {holder}, lock {lock}); "
            "stop it first or give this one its own --db",
        ) from None
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    return fd, created


def _check_path(path: str) -> None:
    """Refuse, before touching anything, a path that cannot be a journal file."""
    p = Path(path)
    if p.exists() and not p.is_file():
        raise JournalError(path, "is not a regular file (expected an SQLite journal file)")
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise JournalError(path, f"cannot create its folder: {exc.strerror}") from None


def _check_schema(db: sqlite3.Connection, path: str) -> None:
    """An existing file must be empty or this journal: another application's tables are never
    written to (a ``CREATE TABLE IF NOT EXISTS`` would add ours beside them)."""
    rows = db.execute("SELECT name FROM sqlite_master WHERE type='table'").fetchall()
    tables = {r[0] for r in rows} - _SQLITE_TABLES
    foreign = sorted(tables - set(_COLUMNS))
    if foreign:
        raise JournalError(
            path,
            f"is an SQLite file of another application (table {foreign[0]!r}); "
            "expected a fleetcal coordinator journal or a new file",
        )
    for table in sorted(tables):
        cols = {r[1] for r in db.execute(f"PRAGMA table_info({table})")}
        missing = ", ".join(repr(c) for c in sorted(_COLUMNS[table] - cols))
        if missing:
            raise JournalError(
                path,
                f"table {table!r} has no column {missing}: another schema, "
                "expected a fleetcal coordinator journal",
            )


class Journal:
    """Append-only journal with snapshots; safe to call from one thread at a time."""

    def __init__(self, path: str | Path, fsync: bool = False) -> None:
        self.path = str(path)
        self._lock_fd: int | None = None
        created = False
        if self.path != ":memory:":
            _check_path(self.path)
            self._lock_fd, created = _lock(self.path)
        try:
            self._db = self._open(fsync)
        except BaseException:
            if created:  # refused: leave the folder as it was (still holding the lock)
                with contextlib.suppress(OSError):
                    os.unlink(lock_path(self.path))
            self._unlock()
            raise
        self._lock = threading.Lock()

    def _open(self, fsync: bool) -> sqlite3.Connection:
        """Connect, check the schema and create what is missing; sqlite errors become one
        :class:`JournalError` naming the file (a text or random file, a read-only place)."""
        db = sqlite3.connect(self.path, isolation_level=None, check_same_thread=False)
        try:
            _check_schema(db, self.path)
            db.execute("PRAGMA journal_mode=WAL")
            db.execute(f"PRAGMA synchronous={'FULL' if fsync else 'NORMAL'}")
            db.executescript(_SCHEMA)
        except sqlite3.Error as exc:
            db.close()
            raise JournalError(
                self.path,
                f"cannot use it as an SQLite journal: {exc} (expected a fleetcal "
                "coordinator journal or a new file in a writable folder)",
            ) from None
        except JournalError:
            db.close()
            raise
        return db

    def _unlock(self) -> None:
        if self._lock_fd is not None:
            with contextlib.suppress(OSError):
                os.close(self._lock_fd)  # closing the fd releases the flock
            self._lock_fd = None

    def close(self) -> None:
        with self._lock:
            self._db.close()
        self._unlock()

    def claim(self, shard: str) -> None:
        """Tie the journal to one coordinator's shard (its site, or site/group) on first use,
        and refuse another's: its robots, charts and pending commands would be restored into
        the wrong site. A journal from before this record is claimed by its next coordinator."""
        with self._lock:
            row = self._db.execute("SELECT shard FROM owner WHERE id = 1").fetchone()
            if row is None:
                self._db.execute("INSERT INTO owner (id, shard) VALUES (1, ?)", (shard,))
            elif row[0] != shard:
                raise JournalError(
                    self.path,
                    f"is the journal of {row[0]!r}, not of this coordinator's {shard!r} (its "
                    "--site and --group): its robots and commands belong there; give this "
                    "coordinator a --db of its own",
                )

    def append(self, kind: str, t: float, body: dict) -> int:
        """Durably append one entry (committed before returning)."""
        return self.append_many([(kind, t, body)])

    def append_many(self, entries: list[tuple[str, float, dict]]) -> int:
        """Append entries in one transaction; return the last sequence number."""
        with self._lock:
            cur = self._db.cursor()
            cur.execute("BEGIN IMMEDIATE")
            try:
                last = 0
                for kind, t, body in entries:
                    cur.execute(
                        "INSERT INTO journal (t, kind, body) VALUES (?, ?, ?)",
                        (t, kind, json.dumps(body, separators=(",", ":"))),
                    )
                    last = cur.lastrowid or last
                    if kind == "decision":
                        self._audit(cur, body, t)
                    elif body.get("kind") == "ack":
                        cur.execute(
                            "UPDATE commands SET status=?, updated_at=? WHERE cmd_id=?",
                            (body["status"], t, body["cmd_id"]),
                        )
                    elif body.get("kind") in ("offline", "retire"):
                        self._abandon(cur, body, t)
                cur.execute("COMMIT")
            except BaseException:
                cur.execute("ROLLBACK")
                raise
        return last

    @staticmethod
    def _audit(cur: sqlite3.Cursor, body: dict, t: float) -> None:
        c = body["cmd"]
        if body["kind"] == "issue":
            cur.execute(
                "INSERT INTO commands (cmd_id, robot, cell, action, reason, issued_at, sends,"
                " status, updated_at) VALUES (?, ?, ?, ?, ?, ?, 1, 'sent', ?)",
                (c["cmd_id"], c["robot_id"], c["cell"], c["action"], c["reason"], t, t),
            )
        elif body["kind"] == "resend":
            cur.execute(
                "UPDATE commands SET sends=sends+1, updated_at=? WHERE cmd_id=?", (t, c["cmd_id"])
            )
        else:
            cur.execute(
                "UPDATE commands SET status=?, updated_at=? WHERE cmd_id=?",
                (body["kind"], t, c["cmd_id"]),
            )

    @staticmethod
    def _abandon(cur: sqlite3.Cursor, body: dict, t: float) -> None:
        """The scheduler drops a robot's open commands when it goes offline (a recalibration is
        queued again) or leaves the fleet: their rows say so instead of staying 'sent'."""
        status = "offline" if body["kind"] == "offline" else "retired"
        cur.execute(
            "UPDATE commands SET status=?, updated_at=?"
            " WHERE robot=? AND status IN ('sent', 'accepted')",
            (status, t, body["robot"]),
        )

    def load(self) -> tuple[dict | None, list[tuple[str, dict]]]:
        """Return (snapshot body or None, entries after it in order)."""
        with self._lock:
            row = self._db.execute("SELECT upto, body FROM snapshot WHERE id=1").fetchone()
            upto, snap = (row[0], json.loads(row[1])) if row else (0, None)
            rows = self._db.execute(
                "SELECT kind, body FROM journal WHERE seq > ? ORDER BY seq", (upto,)
            ).fetchall()
        return snap, [(k, json.loads(b)) for k, b in rows]

    def compact(self, snapshot: dict, upto: int) -> None:
        """Store ``snapshot`` as the state after entry ``upto`` and drop entries up to it."""
        with self._lock:
            cur = self._db.cursor()
            cur.execute("BEGIN IMMEDIATE")
            cur.execute(
                "INSERT OR REPLACE INTO snapshot (id, upto, body) VALUES (1, ?, ?)",
                (upto, json.dumps(snapshot, separators=(",", ":"))),
            )
            cur.execute("DELETE FROM journal WHERE seq <= ?", (upto,))
            cur.execute("COMMIT")

    def commands(self, robot: str | None = None) -> list[dict]:
        q = "SELECT cmd_id, robot, cell, action, reason, issued_at, sends, status FROM commands"
        args: tuple = ()
        if robot is not None:
            q += " WHERE robot=?"
            args = (robot,)
        cols = ("cmd_id", "robot", "cell", "action", "reason", "issued_at", "sends", "status")
        with self._lock:
            rows = self._db.execute(q + " ORDER BY issued_at", args).fetchall()
        return [dict(zip(cols, r, strict=True)) for r in rows]

    def journal_length(self) -> int:
        with self._lock:
            return int(self._db.execute("SELECT COUNT(*) FROM journal").fetchone()[0])
