"""Mutual TLS as the production mode: certificates generated here (a throw-away CA, one
certificate per robot and for the coordinator and an operator), the access-control subjects
are the certificates' common names. Without a certificate nothing connects; with r1's
certificate only r1's keys may be used."""

from __future__ import annotations

import contextlib
import json
import shutil
import subprocess
import time

import pytest
from fleet_procs import CoordinatorProc, wait_for

from fleetcal.fleet import codec, keys
from fleetcal.fleet.transport import Transport, make_config

pytestmark = [
    pytest.mark.network,
    pytest.mark.slow,
    pytest.mark.timeout(120),
    pytest.mark.skipif(shutil.which("openssl") is None, reason="needs the openssl command"),
]

SITE = "tls"


def _openssl(*args: str, cwd) -> None:
    subprocess.run(["openssl", *args], cwd=cwd, check=True, capture_output=True, timeout=30)


def make_pki(d, names: list[str]) -> dict[str, tuple[str, str]]:
    """A CA and, per name, (key, certificate) with CN=name and SAN 127.0.0.1 / localhost."""
    ec = ["-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:P-256", "-nodes"]
    _openssl(
        "req",
        "-x509",
        *ec,
        "-keyout",
        "ca.key",
        "-out",
        "ca.pem",
        "-days",
        "2",
        "-subj",
        "/CN=fleetcal-test-ca",
        "-addext",
        "basicConstraints=critical,CA:TRUE",
        "-addext",
        "keyUsage=critical,keyCertSign,cRLSign",
        cwd=d,
    )
    ext = d / "ext.cnf"
    ext.write_text(
        "subjectAltName=DNS:localhost,IP:127.0.0.1\nbasicConstraints=CA:FALSE\n"
        "extendedKeyUsage=serverAuth,clientAuth\n"
    )
    out = {}
    for n in names:
        _openssl("req", *ec, "-keyout", f"{n}.key", "-out", f"{n}.csr", "-subj", f"/CN={n}", cwd=d)
        _openssl(
            "x509",
            "-req",
            "-in",
            f"{n}.csr",
            "-CA",
            "ca.pem",
            "-CAkey",
            "ca.key",
            "-CAcreateserial",
            "-out",
            f"{n}.pem",
            "-days",
            "2",
            "-extfile",
            "ext.cnf",
            cwd=d,
        )
        out[n] = (str(d / f"{n}.key"), str(d / f"{n}.pem"))
    return out


def client_tls(ca: str, key_cert: tuple[str, str] | None) -> dict:
    t = {"root_ca_certificate": ca, "enable_mtls": True}
    if key_cert is not None:
        t.update(connect_private_key=key_cert[0], connect_certificate=key_cert[1])
    return t


def test_mutual_tls_with_common_names_as_subjects(tmp_path, sims):
    pki = make_pki(tmp_path, ["coordinator", "r1", "r2", "operator"])
    ca = str(tmp_path / "ca.pem")
    key, cert = pki["coordinator"]
    cfg = {
        "site": SITE,
        "fleet": {"c1": ["r1", "r2"]},
        "acl": {"per": "robot", "subject": "cert_common_names", "operators": ["operator"]},
        "tls": {
            "root_ca_certificate": ca,
            "listen_private_key": key,
            "listen_certificate": cert,
            "enable_mtls": True,
            "connect_private_key": key,
            "connect_certificate": cert,
        },
    }
    coord = CoordinatorProc(tmp_path, cfg)
    coord.endpoint = f"tls/127.0.0.1:{coord.port}"
    coord.start()
    try:
        robots = {}
        for r, step in (("r1", 3.0), ("r2", None)):
            tls = client_tls(ca, pki[r])
            robots[r] = sims(
                r,
                {
                    "endpoint": coord.endpoint,
                    "site": SITE,
                    "cells": {"c1": [r]},
                    "batch": False,
                    "robots": {r: {"step_at_s": step, "step_m": 1e-3}} if step else {},
                    "limit_m": 0.5e-3,
                    "rate_hz": 10,
                    "calib_s": 0.3,
                    "duration_s": 10.0,
                    "zenoh": {f"transport/link/tls/{k}": v for k, v in tls.items()},
                },
            )
        op = {"tls": client_tls(ca, pki["operator"])}
        wait_for(lambda: {"r1", "r2"} <= set(coord.status(**op)["robots"]), 20, 0.2, "online")
        # no client certificate: the handshake fails, nothing is exchanged
        with Transport(
            make_config(listen=[], connect=[coord.endpoint], tls=client_tls(ca, None))
        ) as t:
            time.sleep(0.5)
            assert t.peers() == [] and t.get(keys.status(SITE), timeout_s=0.5) == []
        # r1's certificate used against r2 and the queryables
        spoof = {
            "schema": codec.SCHEMA_TELEMETRY,
            "cell": "c1",
            "robot_id": "r2",
            "sim_time_s": 1.0,
            "seq": 2**53 - 6,
            "error_ewma_m": 2e-3,
            "residual_rms_m": 2e-3,
            "temperature_k": 296.0,
            "payload_kg": 1.0,
            "state": "producing",
            "time_since_calibration_s": 1.0,
        }
        with Transport(
            make_config(listen=[], connect=[coord.endpoint], tls=client_tls(ca, pki["r1"]))
        ) as t:
            time.sleep(0.5)
            assert t.peers() != []  # a valid certificate connects
            for _ in range(10):
                with contextlib.suppress(Exception):
                    t.put(f"fleetcal/{SITE}/c1/r2/telemetry", json.dumps(spoof).encode())
                time.sleep(0.05)
            assert t.get(keys.status(SITE), timeout_s=1.0) == []
        res1, res2 = robots["r1"].result(), robots["r2"].result()
        st = coord.status(**op)
        assert res1["calibrations"] == {"r1": 1}
        assert st["robots"]["r2"]["seq"] < 1000 and not res2["commands"]
        assert "rejected_seq_jump" not in st["counters"]  # refused by the policy itself
        assert coord.stop() == 0
    finally:
        coord.stop()
