"""One error type for every bad input, so the CLI can print it cleanly and exit 2."""

from __future__ import annotations

from pathlib import Path


class ConfigError(ValueError):
    """Bad user input: names the file, the line where known, the field and what was expected."""

    def __init__(
        self, file: str | Path | None, field: str, message: str, line: int | None = None
    ) -> None:
        self.file = str(file) if file is not None else None
        self.field = field
        self.message = message
        self.line = line
        super().__init__(self.describe())

    def describe(self) -> str:
        if self.file is None and self.field.startswith("--"):
            return f"{self.field}: {self.message}"  # a command-line option
        where = self.file or "<input>"
        if self.line is not None:
            where += f":{self.line}"
        field = f" field '{self.field}'" if self.field else ""
        return f"{where}:{field} {self.message}"
