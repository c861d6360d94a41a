"""The shipped scenarios: found by name in an installed wheel and in a source checkout alike.

``scenarios/`` at the repository root is the only copy in git. A wheel carries it as
``fleetcal/scenarios/`` (setup.py copies it in at build time); an editable install or a plain
checkout reads the repository folder itself.
"""

from __future__ import annotations

import difflib
import shutil
from dataclasses import dataclass
from pathlib import Path

import yaml

from fleetcal.cells.errors import ConfigError
from fleetcal.cells.option_values import output_dir

_PACKAGE = Path(__file__).resolve().parents[1]


def scenarios_dir() -> Path:
    """Where the shipped scenarios are: inside the package (wheel) or next to it (checkout)."""
    for d in (_PACKAGE / "scenarios", _PACKAGE.parent / "scenarios"):
        if (d / "quickstart.yaml").is_file():
            return d
    raise ConfigError(_PACKAGE / "scenarios", "", "shipped scenarios not found: broken install?")


@dataclass(frozen=True)
class ShippedScenario:
    name: str
    path: Path
    description: str


def shipped() -> list[ShippedScenario]:
    """Every shipped scenario (``*.yaml`` at the top of the folder), sorted by name."""
    out = []
    for p in sorted(scenarios_dir().glob("*.yaml")):
        data = yaml.safe_load(p.read_text(encoding="utf-8")) or {}
        out.append(ShippedScenario(p.stem, p, str(data.get("description", "")).strip()))
    return out


def looks_like_name(arg: str | Path) -> bool:
    """``quickstart`` is a name; ``quickstart.yaml`` and ``dir/x`` are paths."""
    s = str(arg)
    return "/" not in s and "\\" not in s and not s.endswith((".yaml", ".yml"))


def resolve(arg: str | Path, field: str = "scenario") -> Path:
    """A path as given when it exists or looks like a path, else the shipped scenario ``arg``;
    an unknown name says which shipped names are closest (`fleetcal scenarios` lists all)."""
    if not isinstance(arg, str | Path):  # pathlib's own error names no argument
        raise TypeError(
            f"{field}: expected a shipped scenario's name, a file path or a dict of the file's "
            f"keys, got {type(arg).__name__}"
        )
    p = Path(arg)
    if p.is_file() or not looks_like_name(arg):
        return p
    found = scenarios_dir() / f"{arg}.yaml"
    if found.is_file():
        return found
    in_suite = scenarios_dir() / "suite" / f"{arg}.yaml"
    close = difflib.get_close_matches(str(arg), [s.name for s in shipped()], n=3, cutoff=0.6)
    hint = f"did you mean {' or '.join(repr(c) for c in close)}? " if close else ""
    if in_suite.is_file():  # the suite's stems are names to --scenarios, not here
        hint = f"the shipped suite has it as {in_suite} (a folder's --scenarios takes its stem); "
    raise ConfigError(
        None,
        field,
        f"'{arg}' is neither a file nor a shipped scenario; {hint}"
        "`fleetcal scenarios` lists the shipped ones",
    )


def _companions(path: Path) -> list[Path]:
    """Files a scenario needs next to it: relative robot files and its .factory.yml."""
    data = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
    out = []
    for robot in (data.get("cell") or {}).get("robots") or []:
        model = str(robot.get("model", ""))
        if model.endswith((".yaml", ".yml")) and not Path(model).is_absolute():
            out.append(Path(model))
    factory = path.with_name(f"{path.stem}.factory.yml")
    if factory.is_file():
        out.append(Path(factory.name))
    return out


def copy_out(name: str, dest_dir: Path) -> list[Path]:
    """Copy shipped scenario ``name`` (and the files it refers to) into ``dest_dir``; refuse to
    overwrite. Returns the written paths, the scenario first."""
    if not looks_like_name(name):
        raise ConfigError(None, "--copy", f"'{name}' is a path; give a shipped scenario's name")
    src = resolve(name, "--copy")
    output_dir(dest_dir, "--to")
    pairs = [(src, dest_dir / src.name)]
    pairs += [(src.parent / rel, dest_dir / rel) for rel in _companions(src)]
    for _, dst in pairs:
        if dst.exists():
            raise ConfigError(dst, "", "already exists; not overwriting (remove it or pick --to)")
    for s, dst in pairs:
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(s, dst)
    return [dst for _, dst in pairs]
