"""`python -m fleetcal ...` is the `fleetcal` console script."""

import sys

from fleetcal.cli.main import main

sys.exit(main())
