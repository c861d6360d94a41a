"""The argparse type of every path option."""

from __future__ import annotations

import argparse
from pathlib import Path


def path_arg(text: str) -> Path:
    """A path given on the command line. An empty one is refused: Path("") is the current
    folder, where nobody who typed --out "" meant results to go."""
    if not text.strip():
        raise argparse.ArgumentTypeError("an empty path; give a file or folder name")
    return Path(text)
