# Tests calibration from sparse data: two grid points per iteration (6 equations for 27
# parameters), no disturbance. One batch identifies nothing; only history does.
# Since the unmodelled effects landed (transmission error, hardening stiffness, link bending,
# tracker registration drift, temperature gradient; docs/scenarios.md) the truth here holds
# them too, and calibrators see a lagged noisy temperature and the declared payload only.
name: suite_sparse_irb120
description: IRB 120 on the grid, 2 poses per iteration, no disturbance.
tags: [static]
seed: 2002
iterations: 40
cell:
  robots:
    - {id: r0, model: irb120}
poses: {program: grid, count: 64, per_iteration: 2}
