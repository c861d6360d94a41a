"""The layering of docs/design.md holds: cells < policies < fleet < experiments < bench < cli,
zenoh only in the transport, and pure logic free of I/O (contracts in pyproject.toml)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _lint_imports() -> subprocess.CompletedProcess:
    code = "import sys; from importlinter.cli import lint_imports; sys.exit(lint_imports())"
    return subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120
    )


def test_import_contracts_are_kept() -> None:
    res = _lint_imports()
    assert res.returncode == 0, res.stdout + res.stderr
    assert "3 kept, 0 broken" in res.stdout


def test_every_layer_package_says_what_it_may_import() -> None:
    for pkg in ("cells", "policies", "fleet", "experiments", "bench", "cli"):
        doc = (ROOT / "fleetcal" / pkg / "__init__.py").read_text()
        assert doc.startswith('"""') and "import" in doc, pkg
