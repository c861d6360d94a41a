# Tests robustness after convergence: two 3-iteration bursts of 20x tracker noise, 20 %
# outliers and 200 um floor vibration. A calibrator that follows the bursts shows it in the
# worst error after first convergence; recovery is scored after the first burst.
# Since the unmodelled effects landed (transmission error, hardening stiffness, link bending,
# tracker registration drift, temperature gradient; docs/scenarios.md) the truth here holds
# them too, and calibrators see a lagged noisy temperature and the declared payload only.
name: suite_burst_ur5
description: UR5 on the grid, interference bursts at iterations 15 and 28.
tags: [burst]
seed: 1401
iterations: 40
cell:
  robots:
    - {id: r0, model: ur5}
poses: {program: grid, count: 64, per_iteration: 8}
disturbances:
  - {type: burst, start: 15, duration: 3, noise_factor: 20, outlier_rate: 0.2, amplitude_um: 200}
  - {type: burst, start: 28, duration: 3, noise_factor: 20, outlier_rate: 0.2, amplitude_um: 200}
