"""numba recompiles a cached kernel when its own file changes, not when a kernel it calls in
another file does; kernel_cache.depends_on closes that gap. Two tiny modules in a tmp folder,
each run in a fresh process: after the callee's edit, a caller with depends_on returns the
new value, one without still returns the old (numba's limit, which is why it exists)."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

CALLEE = "import numba as nb\n\n\n@nb.njit(cache=True)\ndef value():\n    return {v}\n"
CALLER = """import numba as nb

import callee_mod
from callee_mod import value
{import_line}

@nb.njit(cache=True)
def through():
    return value() + 0

{depends}
"""


def _run(folder: Path, module: str) -> str:
    env = {**os.environ, "PYTHONPATH": str(folder)}
    env.pop("NUMBA_CACHE_DIR", None)
    out = subprocess.run(
        [sys.executable, "-c", f"import {module}; print({module}.through())"],
        capture_output=True, text=True, env=env, cwd=folder, check=True, timeout=120,
    )  # fmt: skip
    return out.stdout.strip()


def test_a_callees_edit_recompiles_a_caller_that_depends_on_it(tmp_path: Path) -> None:
    (tmp_path / "callee_mod.py").write_text(CALLEE.format(v=1))
    (tmp_path / "stamped.py").write_text(
        CALLER.format(
            import_line="from fleetcal.cells.kernel_cache import depends_on",
            depends="depends_on(globals(), callee_mod)",
        )
    )
    (tmp_path / "plain.py").write_text(CALLER.format(import_line="", depends=""))
    assert _run(tmp_path, "stamped") == "1" and _run(tmp_path, "plain") == "1"
    time.sleep(1.1)  # a new mtime for numba's own check of the callee's file
    (tmp_path / "callee_mod.py").write_text(CALLEE.format(v=22))
    assert _run(tmp_path, "stamped") == "22"
    assert _run(tmp_path, "plain") == "1"  # stale: the caller's cache kept the old callee
    assert list((tmp_path / "__pycache__").glob("stamped.through.callees"))
