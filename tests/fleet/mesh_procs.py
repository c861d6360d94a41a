"""Child processes for the router-mesh tests: each in its own process group, logs to files, and
one ``kill_all`` that SIGKILLs every group, so a failing or timed-out test leaves nothing behind."""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

FLEETCAL = str(Path(sys.executable).with_name("fleetcal"))
DOC = Path(__file__).resolve().parents[2] / "docs" / "fleet.md"


class Procs:
    def __init__(self, tmp: Path) -> None:
        self.tmp = tmp
        self.procs: dict[str, subprocess.Popen] = {}

    def start(self, name: str, argv: list[str]) -> subprocess.Popen:
        with open(self.tmp / f"{name}.log", "w") as log:
            p = subprocess.Popen(argv, cwd=self.tmp, stdout=log, stderr=log, start_new_session=True)
        self.procs[name] = p
        return p

    def log(self, name: str) -> str:
        return (self.tmp / f"{name}.log").read_text()

    def wait_log(self, name: str, text: str, timeout_s: float = 30.0) -> None:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if text in self.log(name):
                return
            if self.procs[name].poll() is not None:
                raise AssertionError(f"{name} exited: {self.log(name)[-2000:]}")
            time.sleep(0.05)
        raise AssertionError(f"{name}: no {text!r} within {timeout_s} s: {self.log(name)[-2000:]}")

    def kill(self, name: str, sig: int = signal.SIGKILL, timeout_s: float = 15.0) -> int:
        p = self.procs[name]
        with contextlib.suppress(ProcessLookupError):
            os.killpg(p.pid, sig)
        try:
            return p.wait(timeout_s)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            return p.wait(5)

    def kill_all(self) -> None:
        for p in self.procs.values():
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGKILL)
        for p in self.procs.values():
            with contextlib.suppress(subprocess.TimeoutExpired):
                p.wait(5)


def doc_section(title: str) -> str:
    text = DOC.read_text()
    start = text.index(f"## {title}")
    end = text.find("\n## ", start + 3)
    return text[start : end if end > 0 else None]


def doc_blocks(section: str) -> list[str]:
    """The fenced code blocks of a doc section, in order."""
    return re.findall(r"```[a-z]*\n(.*?)```", section, flags=re.S)


def sim_spec(endpoint: str, site: str, group: str, cells: dict, robots: dict, **kw) -> dict:
    """A scripted-robot spec (fleetcal.experiments.simrobot) for one shard, in client mode."""
    return {
        "endpoint": endpoint,
        "mode": "client",
        "site": site,
        "group": group,
        "cells": cells,
        "robots": robots,
        "rate_hz": 10.0,
        "calib_s": 0.5,
        "warmup_s": 0.5,
        "linger_s": 0.5,
        **kw,
    }


def sim_argv(tmp: Path, name: str, spec: dict) -> list[str]:
    path = tmp / f"{name}.spec.json"
    path.write_text(json.dumps({**spec, "out": str(tmp / f"{name}.out.json")}))
    return [sys.executable, "-m", "fleetcal.experiments.simrobot", str(path)]
