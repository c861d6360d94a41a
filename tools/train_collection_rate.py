"""Collection and update samples per CPU-second of `fleetcal train`, from rsl-rl's own
per-iteration split (OnPolicyRunner.learn times the rollout and the update) with its clock
switched to process time, so another job on the machine does not inflate the figure.

Works on this checkout and on an older one (PYTHONPATH=<old checkout>): the trainer of
commit 0da85f4 and earlier (the gain-on-one-batch actor) takes (scenario, iterations, cells,
...), today's takes the config. Same seed, same cell count, a few PPO iterations:

    python tools/train_collection_rate.py --iterations 4
    PYTHONPATH=/path/to/old python tools/train_collection_rate.py --iterations 3 --cells 12
"""

from __future__ import annotations

import argparse
import inspect
import json
import tempfile
import time
import types
from pathlib import Path


def measure(iterations: int, cells: int | None) -> dict:
    import rsl_rl.runners.on_policy_runner as opr
    import torch

    torch.set_num_threads(1)
    opr.time = types.SimpleNamespace(time=time.process_time)  # rsl-rl's timer -> CPU time
    rows: list[tuple[float, float, int]] = []
    init = opr.OnPolicyRunner.__init__

    def recording_init(self, env, cfg, *a, **k) -> None:
        init(self, env, cfg, *a, **k)
        log = self.logger.log

        def logged(**kw):
            n = cfg["num_steps_per_env"] * env.num_envs
            rows.append((kw["collect_time"], kw["learn_time"], n))
            return log(**kw)

        self.logger.log = logged

    opr.OnPolicyRunner.__init__ = recording_init
    from fleetcal.policies import training

    tmp = Path(tempfile.mkdtemp(prefix="train_rate_"))
    quiet = lambda _s: None  # noqa: E731
    if "scenario" in inspect.signature(training.train).parameters:  # the old trainer
        training.train(None, iterations, cells, tmp / "policy.pt", 0, None, log=quiet)
    else:
        cfg = training.load_train_config(None)
        if cells is not None and cells != len(cfg["training"]["arms_per_cell"]):
            n = len(cfg["training"]["arms_per_cell"])
            raise SystemExit(f"--cells: today's trainer takes its cells from the config ({n})")
        training.train(cfg, iterations, tmp / "policy.pt", tmp / "logs", 0, None, log=quiet)
    collect, update = sum(r[0] for r in rows), sum(r[1] for r in rows)
    samples = sum(r[2] for r in rows)
    return {
        "iterations": len(rows),
        "samples": samples,
        "collect_samples_per_cpu_s": samples / collect,
        "update_samples_per_cpu_s": samples / update,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--iterations", type=int, default=4, help="PPO iterations (default 4)")
    p.add_argument(
        "--cells",
        type=int,
        help="cells, for the old trainer only (today's takes them from its config; there, "
        "only the config's own count is accepted)",
    )
    a = p.parse_args()
    print(json.dumps(measure(a.iterations, a.cells)))


if __name__ == "__main__":
    main()
