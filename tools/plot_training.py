"""Training curve of a policy checkpoint (its metadata history) as a PNG.

    python tools/plot_training.py fleetcal/policies/checkpoints/calibration_policy.pt \
        --out fleetcal/policies/checkpoints/training_curve.png
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from fleetcal.policies.policy_checkpoint import load_actor


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("checkpoints", nargs="+", type=Path)
    p.add_argument("--out", type=Path, required=True)
    a = p.parse_args()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 3.6))
    for path in a.checkpoints:
        _, meta = load_actor(path)
        h = meta["history"]
        it = [r["iteration"] for r in h]
        ax1.plot(it, [r["return"] for r in h], marker=".", label=path.stem)
        ax2.plot(it, [r["final_e_rms_mm"] for r in h], marker=".", label=path.stem)
        sel = meta.get("selected_iteration")
        if sel is not None:  # an early-stopped checkpoint of a longer run
            for ax in (ax1, ax2):
                ax.axvline(sel, ls=":", c="k", lw=1)
        base = meta.get("baseline_return")
        if base is not None and base == base:
            ax1.axhline(base, ls="--", c="grey", lw=1)
    ax1.set(xlabel="PPO iteration", ylabel="mean episode return (per arm)")
    ax2.set(xlabel="PPO iteration", ylabel="final E_rms of training episodes [mm]")
    ax1.legend(fontsize=7)
    fig.suptitle("training across random regimes (each point: one guard chunk)", fontsize=9)
    fig.tight_layout()
    fig.savefig(a.out, dpi=110)
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
