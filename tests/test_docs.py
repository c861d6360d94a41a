"""The docs a new user reads: every relative link resolves, every `fleetcal` command they show
parses with today's CLI, and the cheap ones run."""

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from fleetcal.cli.main import build_parser

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")
FLEETCAL = str(Path(sys.executable).with_name("fleetcal"))


def _links(path: Path) -> list[str]:
    return [m for m in LINK.findall(path.read_text()) if not re.match(r"^[a-z]+:", m)]


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_relative_links_resolve(doc):
    broken = []
    for target in _links(doc):
        rel = target.split("#", 1)[0]
        if rel and not (doc.parent / rel).exists():
            broken.append(target)
    assert not broken, f"{doc.name}: broken links {broken}"


def test_there_are_links_to_check():
    assert sum(len(_links(d)) for d in DOCS) >= 10


def _commands(doc: Path) -> list[list[str]]:
    """Shown commands: code lines that start with `fleetcal` or `.venv/bin/fleetcal`, and
    inline code spans that do (placeholders such as NAME, <x> or [a,b] are left out)."""
    text = doc.read_text()
    shown = [" ".join(m.split()) for m in re.findall(r"`((?:\.venv/bin/)?fleetcal [^`]+)`", text)]
    fenced = False
    for line in re.sub(r"\\\n\s*", " ", text).splitlines():
        fenced ^= line.startswith("```")
        code = fenced or line.startswith("    ")
        if code and re.match(r"^\s*(\.venv/bin/)?fleetcal( |$)", line) and "`" not in line:
            shown.append(line.strip())
    out = []
    for s in shown:
        argv = shlex.split(s, comments=True)
        placeholder = re.compile(r"[<\[]|\.\.\.|^[A-Z]+$|=[A-Z]+$|^[A-Z]+:")
        if not any(placeholder.search(a) for a in argv):
            out.append(argv[1:])
    return out


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_shown_commands_parse(doc, capsys):
    parser = build_parser()
    for argv in _commands(doc):
        try:
            parser.parse_args(argv)
        except SystemExit as exc:
            err = capsys.readouterr().err.strip().splitlines()[-1:]
            if exc.code == 0 or re.search("arguments are required|expected one argument", str(err)):
                continue  # --version; a mention such as `fleetcal run` in prose
            raise AssertionError(f"{doc.name}: `fleetcal {shlex.join(argv)}` fails: {err}") from exc


def test_readme_shows_commands():
    assert len(_commands(ROOT / "README.md")) >= 8


def test_cheap_readme_commands_run(tmp_path):
    readme = [a for a in _commands(ROOT / "README.md") if a[:1] == ["scenarios"]]
    assert readme, "README shows `fleetcal scenarios`"
    for argv in readme:
        proc = subprocess.run(
            [FLEETCAL, *argv], cwd=tmp_path, capture_output=True, text=True, timeout=60
        )
        assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "mine" / "custom_robot.yaml").is_file()
    assert (tmp_path / "mine" / "robots" / "example_arm.yaml").is_file()
