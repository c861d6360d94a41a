"""Command-line values checked before any work starts, so a typo costs one line, not a run.

Here, at the bottom of the layering, so the benchmarks and the CLI share one spelling."""

from __future__ import annotations

import re
import sys
import tempfile
from pathlib import Path

from fleetcal.cells.errors import ConfigError

_IP_PROTOS = ("tcp", "udp", "tls", "quic", "ws")
# zenoh locators may carry ?metadata and #config parts, and an IPv6 host a %zone
_ENDPOINT = re.compile(
    r"^(?P<proto>[a-z-]+)/(?P<host>\[[0-9A-Fa-f:]+(?:%[A-Za-z0-9_.\-]+)?\]|[A-Za-z0-9.\-]+)"
    r":(?P<port>\d+)(?:\?[^#\s]*)?(?:#\S*)?$"
)


def endpoint(text: str, option: str) -> str:
    """A zenoh locator such as ``tcp/127.0.0.1:7447`` (or ``unixsock-stream/PATH``)."""
    if text.startswith("unixsock-stream/") and len(text) > len("unixsock-stream/"):
        return text
    m = _ENDPOINT.match(text)
    if m is None or m["proto"] not in _IP_PROTOS or not 1 <= int(m["port"]) <= 65535:
        raise ConfigError(
            None,
            option,
            f"'{text}' is not a zenoh endpoint; expected PROTO/HOST:PORT with PROTO one of "
            f"{', '.join(_IP_PROTOS)} and PORT 1-65535, e.g. tcp/127.0.0.1:7447",
        )
    return text


def int_list(text: str, option: str, minimum: int = 1) -> list[int]:
    """A comma list of integers, each >= ``minimum``, e.g. ``1,2,4``."""
    out = []
    parts = [p.strip() for p in str(text).split(",")]
    if len(parts) > 1 and not all(parts):
        raise ConfigError(None, option, f"'{text}' has an empty entry; expected e.g. 1,2,4,8")
    for part in parts:
        if not part:
            continue
        if not part.isdigit() or int(part) < minimum:
            raise ConfigError(
                None, option, f"'{part}' is not an integer >= {minimum}; expected e.g. 1,2,4,8"
            )
        out.append(int(part))
    if not out:
        raise ConfigError(None, option, "empty list; expected comma-separated integers, e.g. 1,2,4")
    twice = sorted({n for n in out if out.count(n) > 1})
    if twice:  # each size is one row of a table: a second one only doubles the run
        raise ConfigError(None, option, f"lists {twice} more than once; list each size once")
    return out


def at_least(value: int | None, option: str, minimum: int = 1) -> int | None:
    """An integer option's value, refused below ``minimum`` (None: not given, passes)."""
    if value is not None and value < minimum:
        raise ConfigError(None, option, f"must be >= {minimum} (got {value})")
    return value


def output_dir(path: Path, option: str) -> Path:
    """A folder results go to, created now (parents too) and checked writable: a run finds
    out before its work, not after it, that it cannot keep the results."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise ConfigError(path, option, "is a file, not a folder") from None
    except OSError as exc:
        raise ConfigError(path, option, f"cannot create this folder: {exc.strerror}") from None
    try:  # root passes os.access everywhere: only a real file says the folder takes files
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError as exc:
        raise ConfigError(path, option, f"cannot write in this folder: {exc.strerror}") from None
    return path


def files_in(folder: Path, names: tuple[str, ...] | list[str], option: str) -> None:
    """The files a command will write in folder: any that exists must be a regular file, so
    a folder of that name is found now, not after the work when the write fails."""
    for name in names:
        path = Path(folder) / name
        if path.exists() and not path.is_file():
            raise ConfigError(path, option, f"is a folder where this writes its {name}; move it")


def output_file(path: Path, option: str) -> Path:
    """A file a command will write: its folder is created now and checked writable, and the
    path itself must not be a folder."""
    path = Path(path)
    if path.is_dir():
        raise ConfigError(path, option, "is a folder; expected a file name")
    if path.is_file():  # written in place: the file must take writes, not its folder
        try:
            with open(path, "ab"):
                pass
        except OSError as exc:
            raise ConfigError(path, option, f"cannot write this file: {exc.strerror}") from None
        return path
    output_dir(path.parent, option)
    return path


def existing_file(path: Path | None, option: str) -> Path | None:
    if path is not None and not Path(path).is_file():
        raise ConfigError(path, option, "file not found")
    return path


def torch_file(path: Path | None, option: str) -> Path | None:
    """An output checkpoint path: torch's file, so an ONNX name is refused (export makes those)."""
    if path is not None and Path(path).suffix.lower() == ".onnx":
        raise ConfigError(
            None,
            option,
            f"writes a torch checkpoint (.pt), not ONNX ({path}); then fleetcal export",
        )
    return path


def warn_replaced(path: Path | None, what: str = "this run replaces it when it ends") -> None:
    """Say before the work that an existing file will be replaced (as `fleetcal run` does)."""
    if path is not None and Path(path).is_file():
        print(f"warning: {path} exists; {what}", file=sys.stderr)
