"""Turn pydantic validation failures into ConfigErrors that name the file, line and field."""

from __future__ import annotations

import difflib
import re
from typing import TypeVar

from pydantic import BaseModel, ValidationError

from fleetcal.cells.errors import ConfigError, echo
from fleetcal.cells.yaml_source import YamlDocument

M = TypeVar("M", bound=BaseModel)


SCENARIO_SCHEMA_DOC = "docs/scenarios.md"


def _explain(err: dict, schema_doc: str = SCENARIO_SCHEMA_DOC) -> str:
    kind = err.get("type", "")
    if kind == "extra_forbidden" and "instead_of" in err:
        return f"unknown key, and the required field '{err['instead_of']}' is missing: misspelt?"
    if kind == "extra_forbidden":
        return f"unknown key (check the spelling; see {schema_doc} for the schema)"
    if kind == "missing":
        return "required field is missing"
    msg = str(err.get("msg", "invalid value"))
    got = err.get("input")
    if got is not None and not isinstance(got, dict | list):
        msg += f" (got {echo(got)})"  # user input: a 1 MB string must not become 1 MB of error
    if kind == "string_type" and isinstance(got, bool | int | float):
        # YAML read it as a number or a switch (5, 1e3, yes, off): quotes keep it text
        msg += "; YAML reads this unquoted value as a number or yes/no: quote it to make it text"
    return msg


def validate_document(
    doc: YamlDocument, model: type[M], prefix: str = "", schema_doc: str = SCENARIO_SCHEMA_DOC
) -> M:
    """Validate doc.data against `model`; the first error becomes a ConfigError (an unknown
    key points to schema_doc)."""
    if not isinstance(doc.data, dict):
        raise doc.error(prefix, "expected a mapping of keys at the top level")
    try:
        return model.model_validate(doc.data)
    except ValidationError as exc:
        raise config_error_from(exc, doc, prefix, schema_doc) from None


def field_and_message(
    err: dict, prefix: str = "", schema_doc: str = SCENARIO_SCHEMA_DOC
) -> tuple[str, str]:
    """A pydantic error's field and message. A model-level check names its field by starting
    its message with `field: ` (`disturbances.0.robots: unknown robot(s) ...`): that path
    becomes the error's field, so its line is found too; pydantic's "Value error, " goes."""
    loc = err["loc"]
    if err.get("type") != "extra_forbidden":  # an unknown key is the user's, whatever it reads
        loc = [p for p in loc if not (isinstance(p, str) and _UNION_TAG.match(p))]
    if err.get("type") == "missing" and loc and isinstance(loc[-1], int):  # a short list
        field = ".".join([prefix, *(str(p) for p in loc[:-1])]).strip(".")
        return field, f"has too few values: item {loc[-1] + 1} is missing"
    field = ".".join([prefix, *(str(p) for p in loc)]).strip(".")
    message = _explain(err, schema_doc).removeprefix("Value error, ")
    named = _LEADING_FIELD.match(message)
    if named is not None:
        field = ".".join([field, named.group(1)]).strip(".")
        message = message[named.end() :]
    return field, message


_LEADING_FIELD = re.compile(r"^([A-Za-z_][\w.]*): ")
#: pydantic's name of a union member in an error's location (`list[str]`, `literal['all']`):
#: the schema's, not a key of the file
_UNION_TAG = re.compile(r"^[a-z_-]+\[.*\]$")


def config_error_from(
    exc: ValidationError, doc: YamlDocument, prefix: str, schema_doc: str = SCENARIO_SCHEMA_DOC
) -> ConfigError:
    """The first error as a ConfigError naming the file, line and field."""
    return doc.error(*field_and_message(first_error(exc.errors()), prefix, schema_doc))


def first_error(errors: list) -> dict:
    """The error to report: pydantic lists a missing field before an unknown key beside it,
    but `nam: x` is the user's misspelling of `name`, and only the unknown key has a line."""
    first = errors[0]
    if first.get("type") == "missing":
        parent, wanted = tuple(first["loc"][:-1]), str(first["loc"][-1])
        for e in errors:
            if e.get("type") != "extra_forbidden" or tuple(e["loc"][:-1]) != parent:
                continue
            if difflib.get_close_matches(str(e["loc"][-1]), [wanted], n=1, cutoff=0.6):
                return {**e, "instead_of": wanted}
    return first
