# The cell template of the fleet_factory comparison (`fleetcal factory`, docs/fleet.md): a UR5,
# an IRB 120 and a UR5 in a row; the IRB's reach overlaps both UR5s, the UR5s' do not meet. Five simulated minutes
# per iteration, 300 iterations = 25 h = three shifts of lifelong drift: accelerated joint wear
# and growing backlash, the shop warming at the start of each day shift, a product change on the
# IRB 120 and an encoder fault on the second UR5. The factory runs several copies of this cell
# (other seeds, shifted disturbances; scenarios/fleet_factory.factory.yml). On its own it is an
# ordinary cell scenario for `fleetcal run`.
# Since the unmodelled effects landed (transmission error, hardening stiffness, link bending,
# tracker registration drift, temperature gradient; docs/scenarios.md) the truth here holds
# them too, and calibrators see a lagged noisy temperature and the declared payload only.
name: fleet_factory
description: UR5 + IRB 120 + UR5 in a row, 25 h of wear, thermal shifts, product change, encoder fault.
seed: 51
episodes: 3
iterations: 300
iteration_period_s: 300
cell:
  robots:
    - {id: ur5_a, model: ur5, base: {position_m: [0.0, 0.0, 0.0]}}
    - {id: irb, model: irb120, base: {position_m: [1.2, 0.0, 0.0], rpy_deg: [0, 0, 180]}}
    - {id: ur5_b, model: ur5, base: {position_m: [2.6, 0.0, 0.0], rpy_deg: [0, 0, 180]}}
  tracker: {position_m: [1.3, 2.5, 1.5]}
effects:
  wear: {offset_deg_per_sqrt_h: 0.015, backlash_arcmin_per_h: 0.1}
poses: {program: grid, count: 64, per_iteration: 8}
validation: {count: 20}
disturbances:
  - {type: thermal_ramp, start: 12, delta_K: 4.0}
  - {type: payload_change, start: 110, payload_kg: 3.0, robots: [irb]}
  - {type: thermal_ramp, start: 150, delta_K: -2.0}
  - {type: joint_fault, start: 200, joint: 2, offset_deg: 0.05, robots: [ur5_b]}
  - {type: thermal_ramp, start: 290, delta_K: 3.0}
calibrators:
  - {name: lm, kind: lm}
