"""SQLite (WAL) journal of the coordinator: every event and decision is written, in its own
committed transaction, before the coordinator acts on it.

State is event-sourced: a snapshot of the scheduler plus the journal entries after it. A
restart loads the snapshot and replays the tail, so a coordinator killed with SIGKILL comes back
with the same fleet state. WAL with ``synchronous=NORMAL`` survives a process crash (the
requirement); pass ``fsync=True`` for ``synchronous=FULL`` if power loss must be survived too.
A ``commands`` table keeps one row per command id for audits and the status page.
"""

from __future__ import annotations

import json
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


class Journal:
    """Append-only journal with snapshots; safe to call from one thread at a time."""

    def __init__(self, path: str | Path, fsync: bool = False) -> None:
        self.path = str(path)
        if self.path != ":memory:":
            Path(self.path).parent.mkdir(parents=True, exist_ok=True)
        self._db = sqlite3.connect(self.path, isolation_level=None, check_same_thread=False)
        self._lock = threading.Lock()
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute(f"PRAGMA synchronous={'FULL' if fsync else 'NORMAL'}")
        self._db.executescript(_SCHEMA)

    def close(self) -> None:
        with self._lock:
            self._db.close()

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
