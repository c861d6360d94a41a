# Robustness: an encoder fault steps joint 2's offset by 0.1 deg at iteration 20 (about 1.5 mm
# at the tool); the calibrator must detect and absorb it.
# Since the unmodelled effects landed (transmission error, hardening stiffness, link bending,
# tracker registration drift, temperature gradient; docs/scenarios.md) the truth here holds
# them too, and calibrators see a lagged noisy temperature and the declared payload only.
name: joint_fault
description: UR5 on the grid, +0.1 deg encoder offset step on joint 2 at iteration 20.
seed: 25
episodes: 50
iterations: 50
cell:
  robots:
    - {id: r0, model: ur5}
poses: {program: grid, count: 64, per_iteration: 8}
disturbances:
  - {type: joint_fault, start: 20, joint: 2, offset_deg: 0.1, robots: [r0]}
