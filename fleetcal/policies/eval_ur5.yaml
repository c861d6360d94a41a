# Held-out evaluation of the RL policy on one ur5: a standard single-arm grid calibration with
# every effect on, DESIGN.md's default validation set, a seed the training never used.
# Since the unmodelled effects landed (transmission error, hardening stiffness, link bending,
# tracker registration drift, temperature gradient; docs/scenarios.md) the truth here holds
# them too, and calibrators see a lagged noisy temperature and the declared payload only.
name: rl_eval_ur5
description: single ur5, grid program, all effects on, for paired RL vs classic evaluation
seed: 1001
episodes: 20
iterations: 40
cell:
  robots:
    - {id: ur5, model: ur5}
poses:
  program: grid
  per_iteration: 8
  count: 64
calibrators:
  - {name: lm, kind: lm}
  - {name: iterative_jacobian, kind: iterative_jacobian}
  - {name: ekf, kind: ekf}
  - {name: lm_elastic, kind: lm_elastic}
  # the RL policy's warm start (its actor before PPO): shows what PPO itself added
  - {name: ij_warm_start, kind: iterative_jacobian, options: {gain: 0.5, damping: 1.0}}
  - {name: rl, kind: rl}
