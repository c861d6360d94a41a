"""Load a shipped scenario, change it in Python, run two calibrators on the same seeds, print
the table and save a plot. Run: python examples/two_calibrators.py [OUT_DIR]"""

import sys

import yaml

import fleetcal
from fleetcal.cells.scenario_catalog import resolve

out = sys.argv[1] if len(sys.argv) > 1 else "runs/example"

# the quickstart scenario as a dict, made smaller and noisier
scenario = yaml.safe_load(resolve("quickstart").read_text())
scenario.update(name="quickstart_noisy", episodes=2, iterations=12)
scenario["cell"]["tracker"] = {"radial_um": 30.0}

res = fleetcal.run(scenario, calibrators=["lm", "ekf"])
for row in res.table():
    final = row["final_mm"]
    print(
        f"{row['calibrator']:<4} {row['model']}: final E_rms {final['mean']:.3f} mm "
        f"± {final['std']:.3f} over {final['n']} seeds"
    )
print("plots:", *map(str, res.plot(out)))
