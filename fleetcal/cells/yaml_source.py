"""YAML loading that remembers the line of every key, so errors can point at it.

User files are untrusted: a file is at most :data:`MAX_FILE_BYTES`, must be UTF-8, may nest at
most :data:`MAX_DEPTH` levels, may not use anchors and aliases (six levels of nine aliases in
300 bytes expand to millions of nodes), and may not hold integers longer than
:data:`MAX_INT_DIGITS` digits. A cheap pass over the parser's events checks all of this before
anything is composed or constructed, and every failure is a :class:`ConfigError`.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml

from fleetcal.cells.errors import ConfigError

MAX_FILE_BYTES = 1 << 20
MAX_DEPTH = 64
MAX_INT_DIGITS = 30
_LONG_INT = re.compile(rf"^[-+]?[0-9_]{{{MAX_INT_DIGITS + 1},}}$")


class YamlDocument:
    """Parsed YAML plus a map from dotted field paths to 1-based line numbers."""

    def __init__(self, data: Any, lines: dict[str, int], path: Path | None) -> None:
        self.data = data
        self.lines = lines
        self.path = path

    def line_of(self, field: str) -> int | None:
        """Line of `field` or of its nearest parent that has one."""
        parts = field.split(".")
        while parts:
            key = ".".join(parts)
            if key in self.lines:
                return self.lines[key]
            parts.pop()
        return None

    def error(self, field: str, message: str) -> ConfigError:
        return ConfigError(self.path, field, message, self.line_of(field))


def _walk(root: yaml.Node, lines: dict[str, int], path: Path | None = None) -> None:
    """Record the line of every key path (iterative: depth is bounded, but no recursion). A
    key written twice in one mapping is refused: YAML would keep the second silently."""
    stack: list[tuple[yaml.Node, str]] = [(root, "")]
    while stack:
        node, prefix = stack.pop()
        if isinstance(node, yaml.MappingNode):
            seen: dict[str, int] = {}
            for key_node, value_node in node.value:
                key = f"{prefix}.{key_node.value}" if prefix else str(key_node.value)
                line = key_node.start_mark.line + 1
                if key in seen:
                    why = f"written twice (lines {seen[key]} and {line}); keep one"
                    raise ConfigError(path, key, why, line)
                seen[key] = line
                lines[key] = line
                stack.append((value_node, key))
        elif isinstance(node, yaml.SequenceNode):
            for i, item in enumerate(node.value):
                key = f"{prefix}.{i}" if prefix else str(i)
                lines[key] = item.start_mark.line + 1
                stack.append((item, key))


def _screen(text: str, path: Path | None) -> None:
    """Refuse aliases, deep nesting and over-long integers from the event stream alone."""
    depth = 0
    for ev in yaml.parse(text, Loader=yaml.SafeLoader):
        line = ev.start_mark.line + 1 if ev.start_mark is not None else None
        if isinstance(ev, yaml.AliasEvent) or getattr(ev, "anchor", None):
            raise ConfigError(
                path, "", "YAML anchors and aliases (&name, *name) are not allowed", line
            )
        if isinstance(ev, yaml.MappingStartEvent | yaml.SequenceStartEvent):
            depth += 1
            if depth > MAX_DEPTH:
                raise ConfigError(path, "", f"nesting deeper than {MAX_DEPTH} levels", line)
        elif isinstance(ev, yaml.MappingEndEvent | yaml.SequenceEndEvent):
            depth -= 1
        elif isinstance(ev, yaml.ScalarEvent) and ev.style is None and _LONG_INT.match(ev.value):
            raise ConfigError(
                path, "", f"integer of {len(ev.value)} digits (at most {MAX_INT_DIGITS})", line
            )


def parse_yaml(text: str, path: Path | None = None) -> YamlDocument:
    """Parse YAML text; a syntax error or a refused construct becomes a ConfigError."""
    if len(text) > MAX_FILE_BYTES:
        raise ConfigError(path, "", f"file larger than {MAX_FILE_BYTES} bytes")
    try:
        _screen(text, path)
        node = yaml.compose(text, Loader=yaml.SafeLoader)
        data = yaml.safe_load(text)
    except ConfigError:
        raise
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = mark.line + 1 if mark is not None else None
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]  # (one line)
        if isinstance(exc, yaml.reader.ReaderError):
            problem += " (binary data, or a file that is not UTF-8 text?)"
        raise ConfigError(path, "", f"YAML syntax error: {problem}", line) from None
    except (ValueError, RecursionError, OverflowError) as exc:  # a value PyYAML cannot build
        raise ConfigError(path, "", f"unreadable value: {type(exc).__name__}: {exc}") from None
    lines: dict[str, int] = {}
    if node is not None:
        _walk(node, lines, path)
    return YamlDocument(data, lines, path)


def load_yaml(path: str | Path) -> YamlDocument:
    """Read and parse a YAML file; a missing, huge or non-UTF-8 file is a ConfigError."""
    p = Path(path)
    try:
        if p.is_dir():
            raise ConfigError(p, "", "is a folder, not a YAML file")
        if p.exists() and not p.is_file():  # /dev/null, a pipe, a socket
            raise ConfigError(p, "", "is not a regular file; expected a YAML file")
        if not p.is_file():
            raise ConfigError(p, "", "file not found")
        if p.stat().st_size > MAX_FILE_BYTES:
            raise ConfigError(p, "", f"file larger than {MAX_FILE_BYTES} bytes")
        raw = p.read_bytes()
    except OSError as exc:  # name too long, permission denied, ...
        raise ConfigError(p, "", f"cannot read the file: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(p, "", f"not UTF-8 text (byte {exc.start})") from None
    return parse_yaml(text, p)
