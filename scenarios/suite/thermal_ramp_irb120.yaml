# Tests tracking of a thermal ramp: the ambient rises by 10 K from iteration 10 and the links
# follow with their 20-60 min time constants (5 minutes per iteration, 3.3 h in all), so the
# geometry keeps moving for most of the episode.
# Since the unmodelled effects landed (transmission error, hardening stiffness, link bending,
# tracker registration drift, temperature gradient; docs/scenarios.md) the truth here holds
# them too, and calibrators see a lagged noisy temperature and the declared payload only.
name: suite_thermal_ramp_irb120
description: IRB 120 on the grid, +10 K ambient ramp from iteration 10, 5 min per iteration.
tags: [drift_fault]
seed: 1702
iterations: 40
iteration_period_s: 300
cell:
  robots:
    - {id: r0, model: irb120}
poses: {program: grid, count: 64, per_iteration: 8}
disturbances:
  - {type: thermal_ramp, start: 10, delta_K: 10.0}
