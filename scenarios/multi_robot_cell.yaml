# A shared work cell: two UR5 and two IRB 120 around a table, one laser tracker in the corner.
# The shop warms by 3 K and the floor vibrates for a while (both hit every arm at once); one
# UR5 changes tool. Poses that would collide are skipped, blocked sight lines lose the point.
# Since the unmodelled effects landed (transmission error, hardening stiffness, link bending,
# tracker registration drift, temperature gradient; docs/scenarios.md) the truth here holds
# them too, and calibrators see a lagged noisy temperature and the declared payload only.
name: multi_robot_cell
description: 2 x UR5 + 2 x IRB 120 sharing a cell, shared thermal ramp and floor vibration.
seed: 31
episodes: 20
iterations: 40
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
  - {type: thermal_ramp, start: 10, delta_K: 3.0}
  - {type: vibration, start: 20, duration: 5, amplitude_um: 30}
  - {type: payload_change, start: 25, payload_kg: 4.0, robots: [ur5_b]}
calibrators:
  - {name: lm, kind: lm}
  - {name: ekf, kind: ekf}
  - {name: iterative_jacobian, kind: iterative_jacobian}
