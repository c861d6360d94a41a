"""One error type for every bad input, so the CLI can print it cleanly and exit 2."""

from __future__ import annotations

from pathlib import Path

#: Longest field name or message echoed: the values in them come from user files.
MAX_FIELD = 120
MAX_MESSAGE = 400
#: Longest value of the user's echoed inside a message (`got ...`)
MAX_ECHO = 80


def _cut(text: str, limit: int) -> str:
    return text if len(text) <= limit else f"{text[:limit]}...(+{len(text) - limit} chars)"


def echo(value: object) -> str:
    """A user's value as an error quotes it: its repr, cut to MAX_ECHO characters. A long
    text is cut before it is quoted, so its quotes still close ('abc...'...(+N chars))."""
    if not isinstance(value, str) or len(repr(value)) <= MAX_ECHO:
        return _cut(repr(value), MAX_ECHO)
    head = value[: MAX_ECHO - 2]  # the two quotes
    while len(repr(head)) > MAX_ECHO:  # escapes (\x00) make a repr longer than its text
        head = head[: len(head) * 3 // 4]
    return f"{head!r}...(+{len(value) - len(head)} chars)"


class ConfigError(ValueError):
    """Bad user input: names the file, the line where known, the field and what was expected."""

    def __init__(
        self, file: str | Path | None, field: str, message: str, line: int | None = None
    ) -> None:
        self.file = _cut(str(file), MAX_MESSAGE) if file is not None else None
        self.field = _cut(field, MAX_FIELD)
        self.message = _cut(message, MAX_MESSAGE)
        self.line = line
        super().__init__(self.describe())

    def __reduce__(self):  # picklable, so errors from worker processes keep their fields
        return (type(self), (self.file, self.field, self.message, self.line))

    def describe(self) -> str:
        if self.file is None and self.field.startswith(("--", "fleetcal ")):
            return f"{self.field}: {self.message}"  # a command-line option, or a command
        if self.file is None:  # a command-line argument, or text with no file behind it
            where = f"line {self.line}: " if self.line is not None else ""
            field = f"field '{self.field}' " if self.field else ""
            return f"{where}{field}{self.message}"
        where = self.file
        if self.line is not None:
            where += f":{self.line}"
        if self.field.startswith("--"):  # the option first, then the file it led to
            return f"{self.field}: {where}: {self.message}"
        field = f" field '{self.field}'" if self.field else ""
        return f"{where}:{field} {self.message}"


class UnbuildableWorldError(ConfigError):
    """A seed's world cannot be built (a robot's pose region out of reach from its drawn
    base): the paired runners skip that seed for every calibrator; any other ConfigError is
    the user's input and stops the run."""

    @classmethod
    def of(cls, error: ConfigError) -> UnbuildableWorldError:
        return cls(error.file, error.field, error.message, error.line)
