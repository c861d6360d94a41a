"""The journal's file: one coordinator per file (a lock the kernel drops with its process),
one-line errors for paths that are not a journal (nothing written to them), and a restart on
the same HTTP port right after serving requests."""

from __future__ import annotations

import os
import sqlite3
import subprocess
import sys
import urllib.request
from pathlib import Path

import pytest
from fleet_procs import free_port

from fleetcal.fleet.store import Journal, JournalError

COORDINATOR = [sys.executable, "-m", "fleetcal.cli.coordinator", "coordinator"]


def _fail(db: str, *extra: str) -> str:
    """Run the coordinator on ``db``; it must exit 2 with one line, no traceback."""
    argv = [*COORDINATOR, "--listen", f"tcp/127.0.0.1:{free_port()}", "--db", db, *extra]
    proc = subprocess.run([*argv, "--http-port", "0"], capture_output=True, text=True, timeout=120)
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and lines[0].startswith("error: --db: "), proc.stderr
    return lines[0]


def test_second_journal_on_the_same_file_is_refused(tmp_path):
    db = str(tmp_path / "j.db")
    first = Journal(db)
    with pytest.raises(JournalError, match=f"another coordinator \\(pid {os.getpid()}"):
        Journal(db)
    first.close()
    Journal(db).close()  # released on close


def test_a_symlink_to_a_held_journal_is_refused(tmp_path):
    real = tmp_path / "data" / "j.db"
    first = Journal(real)
    (tmp_path / "link.db").symlink_to(real)
    (tmp_path / "folder").symlink_to(tmp_path / "data")
    for other in (tmp_path / "link.db", tmp_path / "folder" / "j.db"):
        with pytest.raises(JournalError, match="in use by another coordinator"):
            Journal(other)
    assert not (tmp_path / "link.db.lock").exists()
    first.close()
    Journal(tmp_path / "link.db").close()  # released: the symlink opens the same journal


def test_a_sigkilled_holder_does_not_block_a_restart(tmp_path):
    db = str(tmp_path / "j.db")
    code = (
        "from fleetcal.fleet.store import Journal\n"
        f"j = Journal({db!r})\nprint('held', flush=True)\ninput()"
    )
    holder = subprocess.Popen(
        [sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(JournalError, match=f"pid {holder.pid}"):
            Journal(db)
    finally:
        holder.kill()
        holder.wait(10)
    Journal(db).close()


@pytest.mark.network
def test_second_coordinator_on_the_same_db_refuses_to_start(coordinator):
    first = coordinator({"site": "lock"})
    err = _fail(first.db)
    assert first.db in err and f"pid {first.proc.pid}" in err
    assert first.proc.poll() is None  # the first one keeps serving
    first.kill()
    first.start()  # SIGKILL released the lock


def _foreign_sqlite(path: Path, sql: str) -> None:
    db = sqlite3.connect(path)
    db.executescript(sql)
    db.close()


@pytest.mark.parametrize(
    "kind, expect",
    [
        ("directory", "not a regular file"),
        ("random", "cannot use it as an SQLite journal"),
        ("text", "cannot use it as an SQLite journal"),
        ("other_schema", "no column 'body', 'kind'"),
        ("other_app", "another application (table 'users')"),
    ],
)
def test_a_path_that_is_not_a_journal_is_one_line_and_left_alone(tmp_path, kind, expect):
    path = tmp_path / "user.db"
    if kind == "directory":
        path.mkdir()
    elif kind == "random":
        path.write_bytes(os.urandom(8192))
    elif kind == "text":
        path.write_text("robot,error\nr1,0.1\n" * 200)
    elif kind == "other_schema":
        _foreign_sqlite(path, "CREATE TABLE journal (seq INTEGER, t REAL, note TEXT);")
    else:
        _foreign_sqlite(path, "CREATE TABLE users (id INTEGER, name TEXT);")
    before = path.read_bytes() if path.is_file() else None
    err = _fail(str(path))
    assert str(path) in err and expect in err
    if before is not None:
        assert path.read_bytes() == before  # the user's file is untouched
    assert sorted(p.name for p in tmp_path.iterdir()) == ["user.db"]  # nothing left beside it
    if kind.startswith("other"):
        tables = sqlite3.connect(path).execute("SELECT name FROM sqlite_master").fetchall()
        assert len(tables) == 1  # none of ours added beside theirs


def test_an_unwritable_place_is_one_line(tmp_path):
    err = _fail("/proc/fleetcal.db")
    assert "/proc/fleetcal.db" in err and "lock file" in err
    if os.geteuid() != 0:  # root writes into read-only folders anyway
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o555)
        err = _fail(str(ro / "j.db"))
        assert str(ro / "j.db") in err and "writable" in err


@pytest.mark.network
def test_restart_on_the_same_http_port_after_serving_requests(coordinator):
    coord = coordinator({"site": "reuse"})
    for _ in range(5):  # the server closes each connection first: its port goes to TIME-WAIT
        with urllib.request.urlopen(f"http://127.0.0.1:{coord.http_port}/metrics", timeout=10) as r:
            assert r.status == 200
    assert coord.stop() == 0
    coord.start()  # same --http-port, at once
    assert coord.proc.poll() is None


def test_a_journal_belongs_to_one_site_and_group(tmp_path):
    db = str(tmp_path / "j.db")
    j = Journal(db)
    j.claim("plant")
    j.claim("plant")  # its own coordinator again
    with pytest.raises(JournalError, match="is the journal of 'plant', not of this coordinator's"):
        j.claim("plant/g1")
    j.close()
    line = _fail(db, "--site", "other")  # another site's robots and commands stay out of it
    assert "is the journal of 'plant', not of this coordinator's 'other'" in line, line
    again = Journal(db)  # refused without a trace: the lock was let go, the claim unchanged
    with pytest.raises(JournalError, match="'plant'"):
        again.claim("other")
    again.close()


def test_a_journal_from_before_the_claim_is_claimed_by_its_next_coordinator(tmp_path):
    db = str(tmp_path / "old.db")
    Journal(db).close()
    with sqlite3.connect(db) as con:  # the file as an earlier version left it
        con.execute("DROP TABLE owner")
    j = Journal(db)
    j.claim("site")
    j.close()
    later = Journal(db)
    with pytest.raises(JournalError):
        later.claim("elsewhere")
    later.close()
