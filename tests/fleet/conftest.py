"""Fixtures for the fleet's network tests (helpers live in fleet_procs.py)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))  # make fleet_procs importable in any mode

from fleet_procs import CoordinatorProc, SimProc


@pytest.fixture
def coordinator(tmp_path):
    """Factory: coordinator(config_dict, router=False, nofile=None) -> started CoordinatorProc."""
    made: list[CoordinatorProc] = []

    def make(config: dict, router: bool = False, **kw) -> CoordinatorProc:
        c = CoordinatorProc(tmp_path, config, router=router, **kw).start()
        made.append(c)
        return c

    yield make
    for c in made:
        c.stop()


@pytest.fixture
def sims(tmp_path):
    """Factory: sims(name, spec) -> SimProc; leftovers are killed at teardown."""
    made: list[SimProc] = []

    def make(name: str, spec: dict) -> SimProc:
        s = SimProc(tmp_path, name, spec)
        made.append(s)
        return s

    yield make
    for s in made:
        if s.proc.poll() is None:
            s.kill()
