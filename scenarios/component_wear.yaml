# Robustness: lifelong wear. Ten minutes per iteration over 80 iterations (13 h); joint offsets
# random-walk ten times faster than the default and backlash grows 0.5 arcmin per hour.
# Since the unmodelled effects landed (transmission error, hardening stiffness, link bending,
# tracker registration drift, temperature gradient; docs/scenarios.md) the truth here holds
# them too, and calibrators see a lagged noisy temperature and the declared payload only.
name: component_wear
description: UR5, 13 h of accelerated wear, 8 grid poses every 10 minutes.
seed: 22
episodes: 50
iterations: 80
iteration_period_s: 600
cell:
  robots:
    - {id: r0, model: ur5}
effects:
  wear: {offset_deg_per_sqrt_h: 0.03, backlash_arcmin_per_h: 0.5}
poses: {program: grid, count: 64, per_iteration: 8}
calibrators:
  - {name: lm, kind: lm}
  - {name: lm_window10, kind: lm, options: {window: 10}}
  - {name: ekf, kind: ekf}
  # Process noise matched to the wear rate a maintenance engineer would expect for this arm.
  - {name: ekf_wear_tuned, kind: ekf, options: {drift_angle_deg_per_sqrt_h: 0.03, drift_length_um_per_sqrt_h: 30}}
  - {name: iterative_jacobian, kind: iterative_jacobian}
  - {name: lm_elastic_window20, kind: lm_elastic, options: {window: 20}}
