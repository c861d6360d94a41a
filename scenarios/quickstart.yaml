# Quickstart: one UR5 on a workspace grid, every effect on, the classic calibrators and the
# shipped RL policy on the same seeds. Finishes in well under a minute.
name: quickstart
description: One UR5, 64-point workspace grid, 8 poses per iteration, all effects on.
seed: 7
episodes: 4
iterations: 30
cell:
  robots:
    - {id: r0, model: ur5}
poses: {program: grid, count: 64, per_iteration: 8}
validation: {count: 20}
calibrators:
  - {name: lm, kind: lm}
  - {name: iterative_jacobian, kind: iterative_jacobian}
  - {name: ekf, kind: ekf}
  - {name: rl, kind: rl}
