"""Two shards behind two zenoh routers, all real processes on 127.0.0.1: the commands shown in
docs/fleet.md ("Sharded fleet") start the routers and coordinators; scripted robots of each shard
connect to the *other* shard's router, so every record and command crosses the router mesh."""

from __future__ import annotations

import json
import re
import shlex
import subprocess
import urllib.request

import pytest
from fleet_procs import free_port, wait_for
from mesh_procs import FLEETCAL, Procs, doc_blocks, doc_section, sim_argv, sim_spec

from fleetcal.fleet import keys
from fleetcal.fleet.transport import Transport, make_config

pytestmark = [pytest.mark.network, pytest.mark.slow, pytest.mark.timeout(120)]

SITE = "plant"
GROUPS = ("g1", "g2")


def _doc_commands(ports: dict[str, int]) -> list[list[str]]:
    section = doc_section("Sharded fleet")
    lines = [ln for ln in doc_blocks(section)[1].splitlines() if ln.startswith("fleetcal ")]
    out = []
    for ln in lines:
        for doc_port, port in ports.items():
            ln = ln.replace(f"127.0.0.1:{doc_port}", f"127.0.0.1:{port}")
            ln = ln.replace(f"--http-port {doc_port}", f"--http-port {port}")
        out.append(shlex.split(ln)[1:])
    return out


def _shard(t: Transport, group: str) -> dict | None:
    replies = t.get(keys.status(keys.shard_prefix(SITE, group)), timeout_s=1.0)
    return json.loads(replies[0]) if replies else None


def _calibrated(t: Transport, group: str, robots: list[str]) -> bool:
    st = _shard(t, group)
    rows = (st or {}).get("robots", {})
    return all(rows.get(r, {}).get("calibrations", 0) >= 1 for r in robots)


def _dashboard_shards(http_port: int) -> list[str]:
    with urllib.request.urlopen(f"http://127.0.0.1:{http_port}/fleet.json", timeout=5) as r:
        return [s["prefix"] for s in json.loads(r.read())["shards"]]


def _fleet(tmp, argv: list[str], *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [FLEETCAL, *argv, *extra], cwd=tmp, capture_output=True, text=True, timeout=30
    )


def test_two_shards_two_routers_survive_one_shard(tmp_path):
    ports = {p: free_port() for p in ("7501", "7502", "9465", "9466")}
    router_a, router_b, coord_g1, coord_g2, status = _doc_commands(ports)
    (tmp_path / "shard.yaml").write_text(doc_blocks(doc_section("Sharded fleet"))[0])
    ep = {g: f"tcp/127.0.0.1:{ports[p]}" for g, p in (("g1", "7502"), ("g2", "7501"))}
    procs = Procs(tmp_path)
    query = None
    try:
        procs.start("router-a", [FLEETCAL, *router_a])
        procs.start("router-b", [FLEETCAL, *router_b])
        procs.wait_log("router-a", "router started")
        procs.wait_log("router-b", "router started")
        procs.start("g1", [FLEETCAL, *coord_g1])
        procs.start("g2", [FLEETCAL, *coord_g2])
        procs.wait_log("g1", "coordinator started")
        procs.wait_log("g2", "coordinator started")
        # the same cell names in both shards: keys of one shard never reach the other
        cells = {g: {c: [f"{g}-{c}-r{i}" for i in (1, 2, 3)] for c in ("c1", "c2")} for g in GROUPS}
        first = {g: [f"{g}-c1-r1", f"{g}-c2-r1"] for g in GROUPS}
        late = {g: f"{g}-c1-r2" for g in GROUPS}  # crosses its limit after g1 was killed
        for g in GROUPS:
            steps = {r: {"step_at_s": 1.0, "step_m": 1e-3} for r in first[g]}
            steps[late[g]] = {"step_at_s": 9.0, "step_m": 1e-3}
            spec = sim_spec(
                ep[g], SITE, g, cells[g], steps, duration_s=40.0, until_calibrated=True, seed=2
            )
            procs.start(f"sim-{g}", sim_argv(tmp_path, f"sim-{g}", spec))
        query = Transport(make_config(mode="client", connect=[ep["g1"]]))

        # robots of both shards are scheduled, each shard sees exactly its own 6 robots
        for g in GROUPS:
            wait_for(lambda g=g: _calibrated(query, g, first[g]), 25.0, 0.2, f"{g} scheduled")
        out = _fleet(tmp_path, status, "--json")
        assert out.returncode == 0, out.stderr
        rows = {r["prefix"]: r for r in json.loads(out.stdout)}
        assert sorted(rows) == ["plant/g1", "plant/g2"]
        assert all(r["robots"] == 6 and r["online"] == 6 for r in rows.values()), rows
        table = _fleet(tmp_path, status)
        assert table.returncode == 0 and "plant/g1" in table.stdout and "plant/g2" in table.stdout
        (tmp_path / "fleet_table.txt").write_text(table.stdout)
        # each shard's dashboard shows every shard: /fleet.json of g2 lists g1 too
        wait_for(lambda: _dashboard_shards(ports["9466"]) == ["plant/g1", "plant/g2"], 15.0, 0.5)

        # SIGKILL one shard: the other's robots keep being served, its status keeps answering
        procs.kill("g1")
        wait_for(lambda: _calibrated(query, "g2", [late["g2"]]), 20.0, 0.2, "g2 after the kill")
        out = _fleet(tmp_path, status, "--json")
        assert out.returncode == 0, out.stderr
        (only,) = json.loads(out.stdout)
        assert only["prefix"] == "plant/g2" and only["online"] == 6, only
        wait_for(lambda: _dashboard_shards(ports["9466"]) == ["plant/g2"], 15.0, 0.5)

        # the killed shard restarts from its journal and serves the robot that crossed meanwhile
        procs.start("g1-restarted", [FLEETCAL, *coord_g1])
        procs.wait_log("g1-restarted", "coordinator started")
        # calibration counts are the coordinator's own (robots do not report them): restored
        restored = wait_for(lambda: _shard(query, "g1"), 10.0, 0.2, "g1 status after restart")
        assert all(restored["robots"][r]["calibrations"] == 1 for r in first["g1"]), restored
        wait_for(lambda: _calibrated(query, "g1", [late["g1"]]), 20.0, 0.2, "g1 after restart")

        res = {}
        for g in GROUPS:
            assert procs.procs[f"sim-{g}"].wait(40) == 0, procs.log(f"sim-{g}")
            res[g] = json.loads((tmp_path / f"sim-{g}.out.json").read_text())
        for g in GROUPS:  # each stepped robot calibrated exactly once, k=1 per cell held
            assert res[g]["calibrations"] == dict.fromkeys([*first[g], late[g]], 1), res[g]
            assert max(res[g]["max_concurrent"].values()) == 1
            assert res[g]["overlap_violations"] == 0
        # the killed shard's robots rode through the outage on their last calibration
        assert res["g1"]["coordinator_outages"] >= 1
        assert res["g1"]["published_coordinator_down"] > 0
        assert res["g1"]["last_reported"][first["g1"][0]][1] == "done"
        assert res["g2"]["coordinator_outages"] == 0
        assert res["g2"]["published_coordinator_down"] == 0
        for name in ("g2", "g1-restarted"):  # clean stops, exit 0
            assert procs.kill(name, 15) == 0, procs.log(name)[-2000:]
        # routers up, no coordinator behind them: one line, exit 1
        out = _fleet(tmp_path, status, "--timeout-s", "1")
        assert out.returncode == 1 and out.stdout == "", out
        assert out.stderr.startswith("error: no coordinator answered fleetcal/**/coordinator")
        assert len(out.stderr.strip().splitlines()) == 1
        for name in ("router-a", "router-b"):
            assert procs.kill(name, 15) == 0, procs.log(name)[-2000:]
            assert re.search(r'"level": "info", "msg": "router stopped"', procs.log(name))
    finally:
        if query is not None:
            query.close()
        procs.kill_all()
