"""numba recompiles a cached kernel when its own file changes, not when a kernel it calls in
another file does; kernel_cache.depends_on closes that gap. Two tiny modules in a tmp folder,
each run in a fresh process: after the callee's edit, a caller with depends_on returns the
new value, one without still returns the old (numba's limit, which is why it exists), and a
process that imported the old sources and compiles after the edit does not leave its compile
to the processes that come after it. Every cached kernel module of fleetcal names the
modules its kernels reach."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
import time
from pathlib import Path

CELLS = Path(__file__).resolve().parents[2] / "fleetcal" / "cells"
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
PRINT = "import {m}; print({m}.through())"


def _env(folder: Path) -> dict:
    env = {**os.environ, "PYTHONPATH": str(folder)}
    env.pop("NUMBA_CACHE_DIR", None)
    return env


def _run(folder: Path, module: str) -> str:
    out = subprocess.run(
        [sys.executable, "-c", PRINT.format(m=module)],
        capture_output=True, text=True, env=_env(folder), cwd=folder, check=True, timeout=120,
    )  # fmt: skip
    return out.stdout.strip()


def _write(folder: Path, value: int) -> None:
    time.sleep(1.1)  # a new mtime for numba's own check of the callee's file
    (folder / "callee_mod.py").write_text(CALLEE.format(v=value))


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
    # A process that imported the old sources and compiles only after the edit.
    waiting = subprocess.Popen(
        [sys.executable, "-c", "import stamped; input(); " + PRINT.format(m="stamped")],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=_env(tmp_path),
        cwd=tmp_path,
    )  # fmt: skip
    time.sleep(8)  # it has imported (numba and the modules) and waits
    _write(tmp_path, 22)
    assert _run(tmp_path, "stamped") == "22"
    assert _run(tmp_path, "plain") == "1"  # stale: the caller's cache kept the old callee
    late, _ = waiting.communicate("go\n", timeout=120)
    assert late.strip() == "1"  # its own sources, as numba does for a kernel's own file
    assert _run(tmp_path, "stamped") == "22"  # its compile did not pass for the new sources


def _fleetcal_imports(tree: ast.Module) -> set[str]:
    return {
        node.module.rsplit(".", 1)[1]
        for node in ast.walk(tree)
        if isinstance(node, ast.ImportFrom)
        and node.module
        and node.module.startswith("fleetcal.cells.")
    } - {"kernel_cache"}


def _cached_kernels(source: str) -> bool:
    """Whether a module's source defines cached numba kernels (cache=True itself or through
    a JIT options dict, its own or kin_kernels')."""
    return "njit" in source and any(k in source for k in ("cache=True", "'cache': True", "JIT"))


def test_every_kernel_module_names_the_modules_its_kernels_reach() -> None:
    """A module with cached kernels that imports from other fleetcal modules passes
    depends_on every module it imports from, and every module those reach through kernel
    modules (a fused kernel compiles its callees' callees into itself)."""
    trees = {p.stem: ast.parse(p.read_text()) for p in CELLS.glob("*.py")}
    kernels = {m for m, t in trees.items() if _cached_kernels(ast.unparse(t))}
    imports = {m: _fleetcal_imports(t) for m, t in trees.items()}
    for module in sorted(kernels):
        reach, todo = set(), list(imports[module])
        while todo:
            m = todo.pop()
            if m not in reach:
                reach.add(m)
                if m in kernels:
                    todo.extend(imports.get(m, ()))
        if not reach:
            continue
        named = {
            arg.id
            for node in ast.walk(trees[module])
            if isinstance(node, ast.Call) and getattr(node.func, "id", "") == "depends_on"
            for arg in node.args[1:]
            if isinstance(arg, ast.Name)
        }
        assert reach <= named, f"{module}.py: depends_on misses {sorted(reach - named)}"
