# A user's own arm, described in a robot file (scenarios/robots/example_arm.yaml), no code.
# Since the unmodelled effects landed (transmission error, hardening stiffness, link bending,
# tracker registration drift, temperature gradient; docs/scenarios.md) the truth here holds
# them too, and calibrators see a lagged noisy temperature and the declared payload only.
name: custom_robot
description: A user-described 6-axis arm on the workspace grid.
seed: 41
episodes: 10
iterations: 40
cell:
  robots:
    - {id: r0, model: robots/example_arm.yaml, payload_kg: 2.0}
poses: {program: grid, count: 64, per_iteration: 8}
