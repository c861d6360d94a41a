# Training cell for the shipped RL calibration policy: one UR5 and one IRB120, so one
# parameter-shared policy learns both arm types. Every effect on (DESIGN.md defaults), a payload
# change and an ambient ramp mid-episode so the payload and temperature features vary, few
# validation poses to keep training fast. The arms stand 3 m apart: their clearance feature sits
# at its 2 m cap, as in a single-arm cell. Evaluation uses separate single-arm scenarios
# (eval_ur5.yaml, eval_irb120.yaml) with another seed.
# Since the unmodelled effects landed (transmission error, hardening stiffness, link bending,
# tracker registration drift, temperature gradient; docs/scenarios.md) the truth here holds
# them too, and calibrators see a lagged noisy temperature and the declared payload only.
name: rl_train_ur5_irb120
description: RL training cell, UR5 + IRB120, grid program, all effects on, payload change
seed: 7
episodes: 20
iterations: 40
iteration_period_s: 60.0
cell:
  robots:
    - {id: ur5, model: ur5, base: {position_m: [0.0, -1.5, 0.0]}}
    - {id: irb120, model: irb120, base: {position_m: [0.0, 1.5, 0.0]}}
poses:
  program: grid
  per_iteration: 8
  count: 64
validation:
  count: 12
  iso_cycles: 2
disturbances:
  - {type: thermal_ramp, start: 10, delta_K: 4.0}
  - {type: payload_change, start: 20, robots: [ur5], payload_kg: 2.5}
  - {type: payload_change, start: 25, robots: [irb120], payload_kg: 1.5}
calibrators:
  - {name: lm, kind: lm}
  - {name: iterative_jacobian, kind: iterative_jacobian}
  - {name: ekf, kind: ekf}
