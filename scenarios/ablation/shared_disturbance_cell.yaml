# Multi-agent ablation cell: what hits every arm (tracker bursts, floor vibration, an ambient
# ramp) against what hits one (an encoder fault on ur5_a). A single-arm estimator sees a jump
# in its innovations either way; an arm that sees its neighbours' innovations can tell which.
name: shared_disturbance_cell
description: 2 x UR5 + 2 x IRB 120, shared bursts and vibration, one arm's encoder fault.
seed: 41
episodes: 20
iterations: 50
cell:
  robots:
    - {id: ur5_a, model: ur5, base: {position_m: [0.0, 0.0, 0.0]}}
    - {id: ur5_b, model: ur5, base: {position_m: [1.6, 0.0, 0.0], rpy_deg: [0, 0, 180]}}
    - {id: irb_a, model: irb120, base: {position_m: [0.8, -0.9, 0.0], rpy_deg: [0, 0, 90]}}
    - {id: irb_b, model: irb120, base: {position_m: [0.8, 0.9, 0.0], rpy_deg: [0, 0, -90]}}
  obstacles:
    - {name: table, center_m: [0.8, 0.0, 0.05], size_m: [0.5, 0.5, 0.1]}
  tracker: {position_m: [3.0, 2.5, 1.5]}
poses: {program: grid, count: 64, per_iteration: 8}
validation: {count: 20}
disturbances:
  - {type: thermal_ramp, start: 5, delta_K: 4.0}
  - {type: burst, start: 12, duration: 4, noise_factor: 8.0, outlier_rate: 0.1, amplitude_um: 60}
  - {type: joint_fault, start: 25, joint: 2, offset_deg: 0.1, robots: [ur5_a]}
  - {type: vibration, start: 33, duration: 5, amplitude_um: 50}
  - {type: burst, start: 40, duration: 3, noise_factor: 8.0, outlier_rate: 0.1, amplitude_um: 60}
calibrators:
  - {name: lm, kind: lm}
  - {name: ekf, kind: ekf}
