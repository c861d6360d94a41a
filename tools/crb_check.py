"""How close LM gets to the Cramér-Rao bound on a geometry-only twin (every non-geometric
effect off, no outliers): tracker-weighted LM vs isotropic LM, paired seeds.

    python tools/crb_check.py --seeds 10 --robot ur5
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from fleetcal.cells.errors import ConfigError
from fleetcal.cells.option_values import at_least
from fleetcal.cells.robot import BUILTIN_ROBOTS
from fleetcal.cells.scenario_loader import scenario_from_text
from fleetcal.cells.scenario_schema import UNMODELLED, CalibratorEntry
from fleetcal.experiments.episode import run_episode

OFF = ("compliance", "backlash", "thermal", "wear", "repeatability", *UNMODELLED)


def geometry_only(robot: str) -> str:
    return (
        "name: geo\nseed: 5\nepisodes: 1\niterations: 40\n"
        f"cell:\n  robots: [{{id: r0, model: {robot}}}]\n  tracker: {{outlier_rate: 0.0}}\n"
        "poses: {program: grid, count: 64, per_iteration: 8}\nvalidation: {count: 30}\n"
        "effects:\n" + "".join(f"  {e}: {{enabled: false}}\n" for e in OFF)
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--robot", default="ur5", help=f"a built-in model: {', '.join(BUILTIN_ROBOTS)}")
    args = ap.parse_args()
    try:  # bad input is one line, before the first episode
        at_least(args.seeds, "--seeds")
        if args.robot not in BUILTIN_ROBOTS:
            raise ConfigError(
                None, "--robot", f"expected one of {list(BUILTIN_ROBOTS)}, got {args.robot!r}"
            )
        loaded = scenario_from_text(geometry_only(args.robot))
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    variants = {"tracker-weighted": {"scatter_um": 0.0}, "isotropic": {"weighting": "isotropic"}}
    for label, opts in variants.items():
        finals, bounds = [], []
        for ep in range(args.seeds):
            r = run_episode(loaded, CalibratorEntry(name="lm", kind="lm", options=opts), ep)
            finals.append(r.trace_mm[0, -1])
            bounds.append(r.crb_mm[0])
        f, b = np.sqrt(np.mean(np.square(finals))), np.sqrt(np.mean(np.square(bounds)))
        print(f"{args.robot} {label} LM: E_rms {f:.5f} mm, CRB {b:.5f} mm, ratio {f / b:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
