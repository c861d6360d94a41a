# Paper environment 1: static point calibration. A handful of fixed target points measured
# every iteration; the validation poses cover the whole region, so what the fixed points do
# not excite stays unidentified.
# Since the unmodelled effects landed (transmission error, hardening stiffness, link bending,
# tracker registration drift, temperature gradient; docs/scenarios.md) the truth here holds
# them too, and calibrators see a lagged noisy temperature and the declared payload only.
name: static_point_irb120
description: irb120, 10 fixed measurement points re-measured every iteration.
seed: 11
episodes: 50
iterations: 40
cell:
  robots:
    - {id: r0, model: irb120}
poses: {program: static, count: 10, per_iteration: 10}
