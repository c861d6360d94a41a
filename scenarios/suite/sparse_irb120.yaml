# Tests calibration from sparse data: two grid points per iteration (6 equations for 27
# parameters), no disturbance. One batch identifies nothing; only history does.
name: suite_sparse_irb120
description: IRB 120 on the grid, 2 poses per iteration, no disturbance.
tags: [static]
seed: 2002
iterations: 40
cell:
  robots:
    - {id: r0, model: irb120}
poses: {program: grid, count: 64, per_iteration: 2}
