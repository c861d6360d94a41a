# Tests steady-state accuracy with a well-conditioned pose set: a 64-point workspace grid, eight
# points per iteration, no disturbance. The regime where full-history LM should be hard to beat.
# Since the unmodelled effects landed (transmission error, hardening stiffness, link bending,
# tracker registration drift, temperature gradient; docs/scenarios.md) the truth here holds
# them too, and calibrators see a lagged noisy temperature and the declared payload only.
name: suite_workspace_grid_irb120
description: IRB 120, 64-point workspace grid, 8 poses per iteration, no disturbance.
tags: [static]
seed: 1202
iterations: 40
cell:
  robots:
    - {id: r0, model: irb120}
poses: {program: grid, count: 64, per_iteration: 8}
