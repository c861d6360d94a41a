# Paper environment 2: workspace grid. A 4x4x4 grid over the working region, 8 points per
# iteration in a fixed shuffled order.
# Since the unmodelled effects landed (transmission error, hardening stiffness, link bending,
# tracker registration drift, temperature gradient; docs/scenarios.md) the truth here holds
# them too, and calibrators see a lagged noisy temperature and the declared payload only.
name: workspace_grid_irb120
description: irb120, 64-point workspace grid, 8 poses per iteration.
seed: 12
episodes: 50
iterations: 40
cell:
  robots:
    - {id: r0, model: irb120}
poses: {program: grid, count: 64, per_iteration: 8}
