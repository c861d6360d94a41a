# Tests calibration from sparse data: two grid points per iteration (6 equations for 27
# parameters), no disturbance. One batch identifies nothing; only history does.
# Since the unmodelled effects landed (transmission error, hardening stiffness, link bending,
# tracker registration drift, temperature gradient; docs/scenarios.md) the truth here holds
# them too, and calibrators see a lagged noisy temperature and the declared payload only.
name: suite_sparse_ur5
description: UR5 on the grid, 2 poses per iteration, no disturbance.
tags: [static]
seed: 2001
iterations: 40
cell:
  robots:
    - {id: r0, model: ur5}
poses: {program: grid, count: 64, per_iteration: 2}
