"""Fleet coordinator benchmark (same as ``fleetcal bench fleet``).

python tools/bench_fleet.py --robots 10,100,1000,5000 --out runs/bench
"""

from __future__ import annotations

import argparse
import sys

from fleetcal.cli.bench import add_bench_fleet


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench_fleet")
    sub = parser.add_subparsers(dest="bench", required=True)
    add_bench_fleet(sub)
    args = parser.parse_args(["fleet", *(sys.argv[1:] if argv is None else argv)])
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
