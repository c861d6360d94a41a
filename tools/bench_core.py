"""Benchmark of the calibration core (same as `fleetcal bench core`)."""

import sys

from fleetcal.cli.main import main

if __name__ == "__main__":
    sys.exit(main(["bench", "core", *sys.argv[1:]]))
