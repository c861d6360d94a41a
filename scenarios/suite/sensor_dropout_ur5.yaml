# Tests data starvation mid-episode: the tracker loses 80 % of its points from iteration 15 to
# 25 (beam breaks); the estimate must neither wander on the few points left nor stall after.
# Since the unmodelled effects landed (transmission error, hardening stiffness, link bending,
# tracker registration drift, temperature gradient; docs/scenarios.md) the truth here holds
# them too, and calibrators see a lagged noisy temperature and the declared payload only.
name: suite_sensor_dropout_ur5
description: UR5 on the grid, 80 % tracker dropout from iteration 15 to 25.
seed: 1901
iterations: 40
cell:
  robots:
    - {id: r0, model: ur5}
poses: {program: grid, count: 64, per_iteration: 8}
disturbances:
  - {type: sensor_dropout, start: 15, duration: 10, dropout_rate: 0.8}
