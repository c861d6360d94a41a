"""YAML loading that remembers the line of every key, so errors can point at it."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from fleetcal.cells.errors import ConfigError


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


def _walk(node: yaml.Node, prefix: str, lines: dict[str, int]) -> None:
    if isinstance(node, yaml.MappingNode):
        for key_node, value_node in node.value:
            key = f"{prefix}.{key_node.value}" if prefix else str(key_node.value)
            lines[key] = key_node.start_mark.line + 1
            _walk(value_node, key, lines)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            key = f"{prefix}.{i}" if prefix else str(i)
            lines[key] = item.start_mark.line + 1
            _walk(item, key, lines)


def parse_yaml(text: str, path: Path | None = None) -> YamlDocument:
    """Parse YAML text; a syntax error becomes a ConfigError with its line."""
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = mark.line + 1 if mark is not None else None
        problem = getattr(exc, "problem", None) or str(exc)
        raise ConfigError(path, "", f"YAML syntax error: {problem}", line) from None
    lines: dict[str, int] = {}
    if node is not None:
        _walk(node, "", lines)
    return YamlDocument(data, lines, path)


def load_yaml(path: str | Path) -> YamlDocument:
    """Read and parse a YAML file; a missing file is a ConfigError naming it."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(p, "", "file not found")
    return parse_yaml(p.read_text(encoding="utf-8"), p)
