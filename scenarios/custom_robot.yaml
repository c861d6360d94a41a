# A user's own arm, described in a robot file (scenarios/robots/example_arm.yaml), no code.
name: custom_robot
description: A user-described 6-axis arm on the workspace grid.
seed: 41
episodes: 10
iterations: 40
cell:
  robots:
    - {id: r0, model: robots/example_arm.yaml, payload_kg: 2.0}
poses: {program: grid, count: 64, per_iteration: 8}
