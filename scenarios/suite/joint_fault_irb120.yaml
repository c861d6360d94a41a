# Tests reaction to a sudden fault: joint 2's encoder offset steps by 0.1 deg at iteration 20
# (about 0.5 mm at the tool) after the estimate has converged. Long memory averages the step
# away slowly; the target is recovery in at most half the best classic's iterations.
# Since the unmodelled effects landed (transmission error, hardening stiffness, link bending,
# tracker registration drift, temperature gradient; docs/scenarios.md) the truth here holds
# them too, and calibrators see a lagged noisy temperature and the declared payload only.
name: suite_joint_fault_irb120
description: IRB 120 on the grid, +0.1 deg encoder offset step on joint 2 at iteration 20.
tags: [drift_fault, step_fault]
seed: 1502
iterations: 40
cell:
  robots:
    - {id: r0, model: irb120}
poses: {program: grid, count: 64, per_iteration: 8}
disturbances:
  - {type: joint_fault, start: 20, joint: 2, offset_deg: 0.1, robots: [r0]}
