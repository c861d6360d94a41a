# Tests steady-state accuracy when the measurement set is poor: ten fixed points re-measured
# every iteration, validation over the whole region, no disturbance. Target: final E_rms of a
# learned calibrator within 1.1x of LM.
# Since the unmodelled effects landed (transmission error, hardening stiffness, link bending,
# tracker registration drift, temperature gradient; docs/scenarios.md) the truth here holds
# them too, and calibrators see a lagged noisy temperature and the declared payload only.
name: suite_static_point_irb120
description: IRB 120, 10 fixed measurement points every iteration, no disturbance.
tags: [static]
seed: 1102
iterations: 40
cell:
  robots:
    - {id: r0, model: irb120}
poses: {program: static, count: 10, per_iteration: 10}
