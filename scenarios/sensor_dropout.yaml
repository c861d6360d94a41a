# Robustness: the tracker loses 80 % of its points for ten iterations (beam breaks).
# Since the unmodelled effects landed (transmission error, hardening stiffness, link bending,
# tracker registration drift, temperature gradient; docs/scenarios.md) the truth here holds
# them too, and calibrators see a lagged noisy temperature and the declared payload only.
name: sensor_dropout
description: UR5 on the grid, 80 % tracker dropout from iteration 15 to 25.
seed: 24
episodes: 50
iterations: 45
cell:
  robots:
    - {id: r0, model: ur5}
poses: {program: grid, count: 64, per_iteration: 8}
disturbances:
  - {type: sensor_dropout, start: 15, duration: 10, dropout_rate: 0.8}
