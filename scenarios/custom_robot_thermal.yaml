# custom_robot with the regime suite's thermal ramp: the ambient rises by 10 K from iteration
# 10, 5 minutes per iteration. The arm is never in any training; thermal compensation takes
# its links' growth from the arm file's own nominal lengths, so this measures whether the
# compensation and the selector trained with it transfer (docs/benchmarks.md).
name: custom_robot_thermal
description: The user-described arm on the workspace grid, with a +10 K ambient ramp from iteration 10.
seed: 41
episodes: 10
iterations: 40
iteration_period_s: 300
cell:
  robots:
    - {id: r0, model: robots/example_arm.yaml, payload_kg: 2.0}
poses: {program: grid, count: 64, per_iteration: 8}
disturbances:
  - {type: thermal_ramp, start: 10, delta_K: 10.0}
