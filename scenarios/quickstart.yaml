# Quickstart: one UR5 on a workspace grid, every effect on, the classic calibrators (the
# geometric ones, and lm_elastic / ekf_elastic / mhe_elastic that also model joint compliance
# and backlash; mhe_fading is mhe_elastic with a fading memory; mhe_bank runs four fading
# memories and reports the one that predicts best) and the two shipped learned calibrators
# (rl tunes mhe_fading's forgetting; rl_bank picks a member of the bank), on the same seeds.
# Finishes in well under a minute.
# Since the unmodelled effects landed (transmission error, hardening stiffness, link bending,
# tracker registration drift, temperature gradient; docs/scenarios.md) the truth here holds
# them too, and calibrators see a lagged noisy temperature and the declared payload only.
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
  - {name: lm_elastic, kind: lm_elastic}
  - {name: ekf_elastic, kind: ekf_elastic}
  - {name: mhe_elastic, kind: mhe_elastic}
  - {name: mhe_fading, kind: mhe_fading}
  - {name: mhe_bank, kind: mhe_bank}
  - {name: rl, kind: rl}
  - {name: rl_bank, kind: rl_bank}
