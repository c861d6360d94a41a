"""The daemon's edges without a network: operator orders, HTTP methods, the loop's backlog gauge
and the per-record size limit inside batches."""

from __future__ import annotations

import http.client
import json
from collections.abc import Callable

import pytest

from fleetcal.fleet import codec, daemon
from fleetcal.fleet.codec import Telemetry
from fleetcal.fleet.config import CoordinatorConfig
from fleetcal.fleet.daemon import Coordinator
from fleetcal.fleet.http_status import StatusServer


def rec(robot: str, seq: int = 0) -> Telemetry:
    return Telemetry(robot, seq * 0.1, seq, 1e-4, 1e-4, 295.0, 0.0, cell="c1")


@pytest.fixture
def coord(tmp_path):
    c = Coordinator(CoordinatorConfig(db=str(tmp_path / "c.db"), http_port=0, stale_after_s=1.0))
    yield c
    c.journal.close()


def test_orders_for_unknown_robots_are_refused_for_offline_ones_held(coord):
    def control(params: str) -> dict:
        return json.loads(coord._control(params))

    nobody = control("action=abort;robot=nobody")
    assert nobody["ok"] is False and "unknown robot" in nobody["error"]
    coord.core.ingest(rec("r1"), 0.0)
    assert control("action=abort;robot=r1")["ok"] is True
    coord.core.watchdog(5.0)  # r1 goes stale
    assert "held" in control("action=resume;robot=r1")
    coord.core.order("r1", "resume", 5.1)
    assert coord.core.tick(5.2) == []  # not sent to nobody ...
    coord.core.ingest(rec("r1", 1), 6.0)
    assert [c.action for c in coord.core.tick(6.0)] == ["resume"]  # ... but once it is back


def test_an_order_naming_a_parameter_twice_is_refused(coord):
    coord.core.ingest(rec("r1"), 0.0)
    coord.core.ingest(rec("r2"), 0.0)
    for params in ("action=abort;robot=r1;robot=r2", "action=abort;action=resume;robot=r1"):
        out = json.loads(coord._control(params))
        assert out["ok"] is False and "repeated parameter(s)" in out["error"], out
    assert coord._q.empty()  # nothing queued for either robot
    assert json.loads(coord._control("action=abort;robot=r2"))["ok"] is True


def test_an_order_with_an_unknown_parameter_is_refused(coord):
    coord.core.ingest(rec("r1"), 0.0)
    for params in ("action=abort;robot=r1;extra=1", "action=abort;robott=r1;robot=r1"):
        out = json.loads(coord._control(params))
        assert out["ok"] is False and "unknown parameter(s)" in out["error"], out
    assert coord._q.empty()


def _fifo(n: int) -> Callable[[], tuple[str, bytes] | None]:
    """A zenoh-like poll holding ``n`` samples (``n`` < 0: a flood that never empties)."""
    left = [n]
    sample = ("fleetcal/site/c1/r1/telemetry", codec.encode_telemetry(rec("r1")))

    def poll() -> tuple[str, bytes] | None:
        if left[0] == 0:
            return None
        left[0] -= 1
        return sample

    return poll


def _gauges_after_one_turn(coord: Coordinator, polls: list) -> dict[str, float]:
    coord._polls = polls
    coord._collect(0.0)
    coord.transport = None
    coord._refresh(0.0)
    return coord._gauges


def test_queue_depth_is_zero_while_the_loop_empties_its_inputs(coord):
    gauges = _gauges_after_one_turn(coord, [("ack", _fifo(0)), ("tel", _fifo(300))])
    assert gauges["queue_depth"] == 0  # busy, but nothing left waiting
    assert gauges["drained_last_turn"] == 300


def test_queue_depth_counts_inputs_left_unemptied_at_the_cap(coord, monkeypatch):
    monkeypatch.setattr(daemon, "MAX_BATCH_ITEMS", 50)
    polls = [("ack", _fifo(-1)), ("tel", _fifo(7)), ("batch", _fifo(-1))]
    gauges = _gauges_after_one_turn(coord, polls)
    assert gauges["drained_last_turn"] == 50 + 7 + 50  # the cap is per input: tel still read
    assert gauges["queue_depth"] == 50 + 50


@pytest.fixture
def server():
    srv = StatusServer(0, lambda: {"robots": {}}, lambda: "fleetcal_up 1\n")
    srv.start()
    yield srv
    srv.stop()


def _request(srv: StatusServer, method: str, path: str = "/metrics") -> http.client.HTTPResponse:
    conn = http.client.HTTPConnection("127.0.0.1", srv.port, timeout=5)
    conn.request(method, path)
    resp = conn.getresponse()
    resp.body = resp.read()
    conn.close()
    return resp


@pytest.mark.parametrize(
    "method", ["POST", "PUT", "DELETE", "PATCH", "OPTIONS", "TRACE", "CONNECT", "BREW"]
)
def test_other_methods_are_405_with_allow(server, method):
    resp = _request(server, method)
    assert resp.status == 405 and resp.getheader("Allow") == "GET, HEAD"


def test_head_is_get_without_a_body(server):
    get, head = _request(server, "GET"), _request(server, "HEAD")
    assert get.status == head.status == 200 and head.body == b""
    assert head.getheader("Content-Length") == get.getheader("Content-Length") == str(len(get.body))
    assert _request(server, "HEAD", "/nothing").status == 404


def test_a_batch_record_obeys_the_record_size_limit():
    big = json.loads(codec.encode_telemetry(rec("big")))
    big["note"] = "x" * codec.MAX_RECORD_BYTES
    with pytest.raises(codec.CodecError, match="oversized"):
        codec.decode_telemetry(json.dumps(big), "c1", "big")
    small = json.loads(codec.encode_telemetry(rec("small")))
    batch = json.dumps({"schema": codec.SCHEMA_BATCH, "cell": "c1", "records": [big, small]})
    res = codec.decode_batch(batch, "c1")
    assert [r.robot_id for r in res.records] == ["small"] and res.rejected == {"oversized": 1}


def test_a_batch_record_of_another_schema_is_refused():
    huge = json.loads(codec.encode_telemetry(rec("huge")))
    huge["schema"] = "x" * 1_000_000  # a known field, so the size check alone let it through
    own = json.loads(codec.encode_telemetry(rec("own")))  # carries its own schema: accepted
    batch = json.dumps({"schema": codec.SCHEMA_BATCH, "cell": "c1", "records": [huge, own]})
    res = codec.decode_batch(batch, "c1")
    assert [r.robot_id for r in res.records] == ["own"] and res.rejected == {"schema": 1}


def test_a_credentials_file_others_may_read_is_named_in_a_warning(tmp_path, coordinator):
    """A started coordinator says so in its log (the docs ask for 0600): every robot's
    password is in that file."""
    creds = tmp_path / "credentials.txt"
    creds.write_text("r1:secret\n")
    for mode, warned in ((0o644, True), (0o600, False)):
        creds.chmod(mode)
        c = coordinator({"site": "creds", "auth": {"dictionary_file": str(creds)}})
        lines = [e.get("msg", "") for e in c.logs()]
        assert any("is readable by other users (mode 644)" in m for m in lines) is warned, lines
        c.stop()


def test_a_batch_of_robots_going_offline_lands_whole_before_a_decision(coord):
    """Two robots' liveliness tokens go in one batch: no decision may see the second still
    online (it would be handed the slot the first one freed, then dropped)."""
    from fleetcal.fleet import keys

    for r in ("r1", "r2", "r3"):
        coord.core.ingest(rec(r), 0.0)
        coord.core.on_liveliness(r, True, 0.0, cell="c1")
    site = coord.cfg.prefix
    gone = [("live", keys.liveliness(site, "c1", r), b"") for r in ("r1", "r2")]
    gone.insert(1, ("order", "r3", b"resume"))  # an operator's order between them
    seen: list[tuple[bool, bool]] = []
    tick = coord.core.tick

    def watched_tick(now: float) -> list:
        seen.append((coord.core.views["r1"].online, coord.core.views["r2"].online))
        return tick(now)

    coord.core.tick = watched_tick
    coord._publish = lambda cmds: None
    coord._collect = lambda timeout_s: list(gone)
    coord.step()
    assert seen and all(state == (False, False) for state in seen), seen
