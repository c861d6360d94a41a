"""Multi-agent cell throughput against arm count (same as `fleetcal bench cell`)."""

import sys

from fleetcal.cli.main import main

if __name__ == "__main__":
    sys.exit(main(["bench", "cell", *sys.argv[1:]]))
