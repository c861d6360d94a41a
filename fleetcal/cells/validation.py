"""Turn pydantic validation failures into ConfigErrors that name the file, line and field."""

from __future__ import annotations

from typing import TypeVar

from pydantic import BaseModel, ValidationError

from fleetcal.cells.errors import ConfigError
from fleetcal.cells.yaml_source import YamlDocument

M = TypeVar("M", bound=BaseModel)
MAX_ECHO = 80


def _explain(err: dict) -> str:
    kind = err.get("type", "")
    if kind == "extra_forbidden":
        return "unknown key (check the spelling; see docs/scenarios.md for the schema)"
    if kind == "missing":
        return "required field is missing"
    msg = str(err.get("msg", "invalid value"))
    got = err.get("input")
    if got is not None and not isinstance(got, dict | list):
        text = repr(got)  # user input: a 1 MB string must not become a 1 MB error line
        if len(text) > MAX_ECHO:
            text = f"{text[:MAX_ECHO]}...(+{len(text) - MAX_ECHO} chars)"
        msg += f" (got {text})"
    return msg


def validate_document(doc: YamlDocument, model: type[M], prefix: str = "") -> M:
    """Validate doc.data against `model`; the first error becomes a ConfigError."""
    if not isinstance(doc.data, dict):
        raise doc.error(prefix, "expected a mapping of keys at the top level")
    try:
        return model.model_validate(doc.data)
    except ValidationError as exc:
        first = exc.errors()[0]
        field = ".".join(str(p) for p in first["loc"])
        if prefix:
            field = f"{prefix}.{field}" if field else prefix
        raise doc.error(field, _explain(first)) from None


def config_error_from(exc: ValidationError, doc: YamlDocument, prefix: str) -> ConfigError:
    first = exc.errors()[0]
    field = ".".join([prefix, *(str(p) for p in first["loc"])]).strip(".")
    return doc.error(field, _explain(first))
