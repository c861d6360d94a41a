"""The one build step pyproject.toml cannot declare: ship ``scenarios/`` inside the wheel.

``scenarios/`` at the repository root stays the only copy in git; building a wheel copies it to
``fleetcal/scenarios/`` (found by ``fleetcal.cells.scenario_catalog``). Editable installs read
the repository folder directly, so nothing is copied for them.
"""

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

SCENARIO_FILES = ("*.yaml", "*.yml", "robots/*.yaml", "suite/*.yaml")


class build_py_with_scenarios(build_py):  # noqa: N801 (setuptools command naming)
    def run(self) -> None:
        super().run()
        if getattr(self, "editable_mode", False):
            return
        src = Path(__file__).resolve().parent / "scenarios"
        dst = Path(self.build_lib) / "fleetcal" / "scenarios"
        for pattern in SCENARIO_FILES:
            for f in src.glob(pattern):
                target = dst / f.relative_to(src)
                target.parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(f, target)


setup(cmdclass={"build_py": build_py_with_scenarios})
