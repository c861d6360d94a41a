"""Coordinator config mistakes found before zenoh starts: raw overrides that would undo the
loopback-only rule, an access policy nobody can pass, missing credential files, files that are
not a mapping, booleans for numbers. Each is one line naming the file and field, exit 2."""

from __future__ import annotations

import json
import re
import socket
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from fleet_procs import free_port
from pydantic import ValidationError

from fleetcal.cells.errors import echo
from fleetcal.fleet.agent import agent_config
from fleetcal.fleet.config import ConfigShapeError, CoordinatorConfig, FileValueError


def _coordinator_fails(tmp_path: Path, config: str, name: str = "c.yaml") -> str:
    (tmp_path / name).write_text(config)
    argv = ["coordinator", "--config", name, "--db", "c.db", "--http-port", "0"]
    proc = subprocess.run(
        [sys.executable, "-m", "fleetcal.cli.coordinator", *argv],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=tmp_path,
    )
    assert proc.returncode == 2, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert not (tmp_path / "c.db").exists()  # refused before the journal was opened
    return lines[0]


@pytest.mark.parametrize(
    ("zenoh", "field"),
    [
        ({"listen/endpoints": ["tcp/0.0.0.0:7450"]}, "'listen'"),
        ({"listen": {"endpoints": ["tcp/0.0.0.0:7450"]}}, "'listen'"),
        ({"/listen//endpoints": ["tcp/0.0.0.0:7450"]}, "'listen'"),
        ({"connect/endpoints": ["tcp/10.0.0.1:7447"]}, "'connect'"),
        ({"mode": "router"}, "'router'"),
        ({"transport/auth/usrpwd/dictionary_file": "x"}, "'auth'"),
        ({"transport": {"link": {"tx": {"lease": 1000}}}}, "'auth'"),
        ({"transport/link/tls/root_ca_certificate": "x"}, "'tls'"),
        ({"access_control": {"enabled": False}}, "'access_control' or 'acl'"),
    ],
)
def test_zenoh_overrides_may_not_set_what_the_config_owns(zenoh, field):
    with pytest.raises(ValidationError, match=re.escape(f"is set by the field {field}")):
        CoordinatorConfig(zenoh=zenoh)


@pytest.mark.parametrize(
    "zenoh",
    [
        {"scouting/multicast/enabled": True},
        {"scouting/multicast/listen": True},
        {"scouting": {"gossip": {"enabled": False}}},  # a parent resets multicast to zenoh's on
    ],
)
def test_multicast_scouting_needs_authentication(tmp_path, zenoh):
    with pytest.raises(ValidationError, match="multicast scouting, which needs auth"):
        CoordinatorConfig(zenoh=zenoh)
    creds = tmp_path / "creds.txt"
    creds.write_text("r1:secret\n")
    assert CoordinatorConfig(zenoh=zenoh, auth={"dictionary_file": str(creds)}).zenoh == zenoh


def test_other_zenoh_overrides_still_apply():
    cfg = CoordinatorConfig(zenoh={"transport/link/tx/lease": 10000, "listen/timeout_ms": 500})
    assert cfg.zenoh["transport/link/tx/lease"] == 10000
    off = CoordinatorConfig(zenoh={"scouting/multicast/enabled": False})  # only tightens
    assert off.zenoh == {"scouting/multicast/enabled": False}


@pytest.mark.parametrize(
    "zenoh",
    [
        {"plugins/rest/http_port": 8000},
        {"plugins_loading/enabled": True},
        {"adminspace/permissions/write": True},
        {"adminspace": {"enabled": True}},  # a parent resets write to whatever it says
    ],
)
def test_no_session_loads_plugins_or_opens_its_admin_space_to_writes(zenoh):
    with pytest.raises(ValidationError, match=r"plugin|rewrite this session's config"):
        CoordinatorConfig(zenoh=zenoh)
    with pytest.raises(ValueError, match=r"plugin|rewrite this session's config"):
        agent_config(["tcp/127.0.0.1:7447"], overrides=zenoh)
    off = {"adminspace/permissions/write": False, "adminspace/enabled": True}
    assert CoordinatorConfig(zenoh=off).zenoh == off  # reading the admin space stays possible
    agent_config(["tcp/127.0.0.1:7447"], overrides=off)


def test_an_override_of_the_listen_endpoints_binds_nothing(tmp_path):
    """The reported bypass: the override would have listened on 0.0.0.0 unauthenticated."""
    port, exposed = free_port(), free_port()
    config = yaml.safe_dump(
        {
            "listen": [f"tcp/127.0.0.1:{port}"],
            "zenoh": {"listen/endpoints": [f"tcp/0.0.0.0:{exposed}"]},
        }
    )
    line = _coordinator_fails(tmp_path, config)
    assert line == (
        "error: c.yaml:3: field 'zenoh' key 'listen/endpoints' is set by the field 'listen': "
        "use that field"
    )
    with socket.socket() as s:
        s.bind(("0.0.0.0", exposed))  # still free: nothing listened there


def test_robot_sessions_refuse_endpoint_and_scouting_overrides():
    for bad in (
        {"listen/endpoints": ["tcp/0.0.0.0:7450"]},
        {"scouting/multicast/enabled": True},
        {"scouting": {}},
        {"transport/auth/usrpwd/user": "r2"},
        {"mode": "router"},
    ):
        with pytest.raises(ValueError, match="not by an override"):
            agent_config(["tcp/127.0.0.1:7447"], overrides=bad)
    cfg = agent_config(["tcp/127.0.0.1:7447"], overrides={"transport/link/tls/enable_mtls": True})
    assert json.loads(cfg.get_json("transport/link/tls/enable_mtls")) is True
    assert json.loads(cfg.get_json("listen/endpoints")) == []


def test_acl_without_authentication_is_refused(tmp_path):
    line = _coordinator_fails(tmp_path, "fleet: {c1: [r1]}\nacl: {per: robot}\n")
    assert line.startswith(
        "error: c.yaml:2: field 'acl' needs auth.dictionary_file or tls.enable_mtls"
    )
    creds = tmp_path / "creds.txt"
    creds.write_text("r1:secret\n")
    ok = CoordinatorConfig(fleet={"c1": ["r1"]}, acl={}, auth={"dictionary_file": str(creds)})
    assert ok.access_policy()["default_permission"] == "deny"


@pytest.mark.parametrize(
    ("name", "text", "kind"),
    [("l.yaml", "- a\n- b\n", "list"), ("s.yaml", "hello\n", "str"), ("l.json", "[1, 2]", "list")],
)
def test_a_config_that_is_not_a_mapping(tmp_path, name, text, kind):
    line = _coordinator_fails(tmp_path, text, name)
    assert line == f"error: {name}: expected a mapping of keys at the top level " + (
        f"(site: ..., listen: [...]), not a {kind}"
    )
    with pytest.raises(ConfigShapeError):
        CoordinatorConfig.load(tmp_path / name)


@pytest.mark.parametrize(
    ("name", "text"),
    [("e.yaml", ""), ("c.yaml", "# site: plant\n"), ("d.yaml", "---\n"), ("n.json", "null")],
)
def test_an_empty_config_is_refused_not_read_as_the_defaults(tmp_path, name, text):
    line = _coordinator_fails(tmp_path, text, name)  # a truncated deploy file, most likely
    assert line.startswith(f"error: {name}: is empty: expected a mapping of keys"), line
    assert "leave out --config" in line


def _refused(**cfg) -> str:
    with pytest.raises(ValidationError) as exc:
        CoordinatorConfig(**cfg)
    return str(exc.value)


def test_an_exclusion_of_robots_outside_the_declared_fleet_is_refused(tmp_path):
    fleet = {"c1": ["r1", "r2"]}
    assert "overlaps.0: 'r2x' is not in the declared fleet (r1, r2)" in _refused(
        fleet=fleet, overlaps=[["r1", "r2x"]]
    )
    assert "overlap_groups.0: 'r9' is not in the declared fleet" in _refused(
        fleet=fleet, overlap_groups=[["r1", "r2", "r9"]]
    )
    ws = {"r9": {"base_m": [0, 0, 0], "reach_m": 1.0}}
    assert "workspaces.r9: 'r9' is not in the declared fleet" in _refused(
        fleet=fleet, workspaces=ws
    )
    assert "names 'r1' twice" in _refused(overlaps=[["r1", "r1"]])  # with a fleet or without
    line = _coordinator_fails(tmp_path, "fleet: {c1: [r1, r2]}\noverlaps: [[r1, r2x]]\n")
    assert line == "error: c.yaml:2: field 'overlaps.0' 'r2x' is not in the declared fleet (r1, r2)"
    ok = CoordinatorConfig(fleet=fleet, overlaps=[["r1", "r2"]], overlap_groups=[["r1", "r2"]])
    assert len(ok.overlap_pairs()) == 1
    CoordinatorConfig(overlaps=[["r1", "r2x"]])  # robots that enrol: any id may come


def test_credential_files_are_checked_in_the_config(tmp_path):
    missing = tmp_path / "nope.txt"
    line = _coordinator_fails(tmp_path, f"auth: {{dictionary_file: {missing}}}\n")
    want = (
        f"error: c.yaml:1: field 'auth.dictionary_file' file not found (got {echo(str(missing))})"
    )
    assert line == want
    line = _coordinator_fails(tmp_path, f"auth: {{dictionary_file: {tmp_path}}}\n")
    assert "field 'auth.dictionary_file' is a directory, not a file" in line
    line = _coordinator_fails(tmp_path, "auth: {dictionary_file: /dev/null}\n")
    assert "field 'auth.dictionary_file' is not a regular file" in line
    line = _coordinator_fails(
        tmp_path, f"tls: {{enable_mtls: true, root_ca_certificate: {missing}}}\n"
    )
    assert "field 'tls.root_ca_certificate' file not found" in line


@pytest.mark.parametrize(
    "bad", [{"stale_after_s": True}, {"http_port": False}, {"triggers": {"limit_mm": True}}]
)
def test_booleans_are_not_numbers(bad):
    with pytest.raises(ValidationError, match=r"expected (a number|an integer), got (False|True)"):
        CoordinatorConfig(**bad)


@pytest.mark.parametrize("bad", [{"http_port": "9464"}, {"http_port": 9464.0}])
def test_whole_number_fields_take_integers_only(bad):
    with pytest.raises(ValidationError, match="http_port: expected an integer"):
        CoordinatorConfig(**bad)


def test_whole_numbers_still_fill_float_fields():
    cfg = CoordinatorConfig(stale_after_s=2, triggers={"limit_mm": 1}, workspaces={})
    assert cfg.stale_after_s == 2.0 and cfg.triggers.limit_mm == 1.0


@pytest.mark.parametrize("bad", ["tpc/127.0.0.1:17521", "tcp/127.0.0.1", "tcp/127.0.0.1:0"])
def test_an_endpoint_that_is_no_locator_is_named_in_the_config(tmp_path, bad):
    line = _coordinator_fails(tmp_path, yaml.safe_dump({"listen": [bad]}))
    assert line.startswith("error: c.yaml:1: field 'listen'") and "is not a zenoh endpoint" in line
    with pytest.raises(ValidationError, match="is not a zenoh endpoint"):
        CoordinatorConfig(connect=[bad])


def test_a_start_that_cannot_listen_leaves_no_journal_behind(tmp_path):
    port = free_port()
    with socket.socket() as holder:  # the port is taken, as by another coordinator
        holder.bind(("127.0.0.1", port))
        holder.listen()
        argv = ["coordinator", "--listen", f"tcp/127.0.0.1:{port}", "--db", "c.db"]
        proc = subprocess.run(
            [sys.executable, "-m", "fleetcal.cli.coordinator", *argv, "--http-port", "0"],
            capture_output=True, text=True, timeout=60, cwd=tmp_path,
        )  # fmt: skip
    assert proc.returncode == 2 and "address already in use" in proc.stderr, proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # no c.db, -wal, -shm or .lock


def test_an_empty_journal_path_is_refused():
    with pytest.raises(ValidationError, match="journal's file path"):
        CoordinatorConfig(db="")


@pytest.mark.parametrize(
    ("locator", "local"),
    [
        ("tcp/127.0.0.1:7447#iface=lo", True),
        ("tcp/127.0.0.1:7447?prio=1-7", True),
        ("tcp/[::1%lo]:7447", True),
        ("tcp/0.0.0.0:7447?x=127.0.0.1:5", False),
    ],
)
def test_locators_with_metadata_config_or_a_zone_are_zenohs(locator, local):
    from fleetcal.fleet.config import is_loopback

    assert is_loopback(locator) is local
    if local:
        assert CoordinatorConfig(listen=[locator]).listen == [locator]
    else:
        with pytest.raises(ValidationError, match="not loopback"):
            CoordinatorConfig(listen=[locator])


@pytest.mark.parametrize(
    "config",
    ['http_port: "9464"\n', "listen: [tcpp/127.0.0.1:7447]\n", 'db: ""\n'],
    ids=["http_port", "listen", "db"],
)
def test_a_flag_replacing_a_bad_file_value_still_refuses_the_file(tmp_path, config):
    """The next start without the flag would fail: this one fails now, naming the file."""
    (tmp_path / "c.yaml").write_text(config)
    with pytest.raises(FileValueError):
        CoordinatorConfig.load(
            tmp_path / "c.yaml", http_port=0, listen=["tcp/127.0.0.1:7999"], db="c.db"
        )
    field = config.split(":")[0]
    line = _coordinator_fails(tmp_path, config)  # --db and --http-port on the command line
    assert line.startswith(f"error: c.yaml:1: field '{field}'"), line  # with the file's line


def test_the_documented_config_file_loads(tmp_path):
    doc = (Path(__file__).resolve().parents[2] / "docs" / "fleet.md").read_text()
    block = doc.split("A config file (every key optional", 1)[1].split("```yaml\n", 1)[1]
    data = yaml.safe_load(block.split("```", 1)[0])
    cfg = CoordinatorConfig.model_validate(data)
    assert cfg.site == "site1" and len(cfg.overlap_pairs()) == 1 + 3 + 1  # pair, group, spheres
