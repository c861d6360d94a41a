# Tests a shared disturbance against an arm's own fault in one cell: two UR5 and an IRB 120 on
# one tracker. A burst of tracker noise, outliers and floor vibration hits every arm at once at
# iteration 12 (the scored disturbance, listed first), the shop warms by 6 K from 20 (every arm
# again), and only ur5_b's joint 3 encoder steps by 0.08 deg at 30. Neighbour statistics are
# what can tell the shared events (ignore the burst, follow the ramp) from the own fault.
# Since the unmodelled effects landed (transmission error, hardening stiffness, link bending,
# tracker registration drift, temperature gradient; docs/scenarios.md) the truth here holds
# them too, and calibrators see a lagged noisy temperature and the declared payload only.
name: suite_shared_disturbance_cell
description: 2 x UR5 + IRB 120, shared +6 K ramp and burst, own joint fault on ur5_b.
tags: [shared_disturbance]
seed: 2101
iterations: 40
iteration_period_s: 120
cell:
  robots:
    - {id: ur5_a, model: ur5, base: {position_m: [0.0, 0.0, 0.0]}}
    - {id: ur5_b, model: ur5, base: {position_m: [1.6, 0.0, 0.0], rpy_deg: [0, 0, 180]}}
    - {id: irb_a, model: irb120, base: {position_m: [0.8, -0.9, 0.0], rpy_deg: [0, 0, 90]}}
  obstacles:
    - {name: table, center_m: [0.8, 0.0, 0.05], size_m: [0.5, 0.5, 0.1]}
  tracker: {position_m: [3.0, 2.5, 1.5]}
poses: {program: grid, count: 64, per_iteration: 8}
validation: {count: 20}
disturbances:
  - {type: burst, start: 12, duration: 3, noise_factor: 20, outlier_rate: 0.2, amplitude_um: 200}
  - {type: thermal_ramp, start: 20, delta_K: 6.0}
  - {type: joint_fault, start: 30, joint: 3, offset_deg: 0.08, robots: [ur5_b]}
