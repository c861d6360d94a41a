# custom_robot with the regime suite's step fault: a 0.1 degree zero-offset step on joint 2 at
# iteration 20. The arm is never in any training, so this measures how a learned calibrator's
# fault handling transfers to an arm it has not seen (docs/benchmarks.md).
name: custom_robot_fault
description: The user-described arm on the workspace grid, with a 0.1 deg joint-2 step fault.
seed: 41
episodes: 10
iterations: 40
cell:
  robots:
    - {id: r0, model: robots/example_arm.yaml, payload_kg: 2.0}
poses: {program: grid, count: 64, per_iteration: 8}
disturbances:
  - {type: joint_fault, start: 20, joint: 2, offset_deg: 0.1, robots: [r0]}
