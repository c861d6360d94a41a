# Tests tracking of slow continuous drift: ten minutes per iteration (6.7 h in all), joint
# offsets random-walk ten times faster than the default and backlash grows 0.5 arcmin per
# hour. No discrete disturbance: the right memory length is short, not infinite.
# Since the unmodelled effects landed (transmission error, hardening stiffness, link bending,
# tracker registration drift, temperature gradient; docs/scenarios.md) the truth here holds
# them too, and calibrators see a lagged noisy temperature and the declared payload only.
name: suite_component_wear_ur5
description: UR5, 6.7 h of accelerated wear, 8 grid poses every 10 minutes.
tags: [drift_fault]
seed: 1601
iterations: 40
iteration_period_s: 600
cell:
  robots:
    - {id: r0, model: ur5}
effects:
  wear: {offset_deg_per_sqrt_h: 0.03, backlash_arcmin_per_h: 0.5}
poses: {program: grid, count: 64, per_iteration: 8}
