# Tests calibration from production-path measurements at speed: inverse dynamics drives the
# compliance, a 3 kg part rides on half of each cycle, and the shop warms by 4 K from
# iteration 15 (the disturbance whose recovery is scored).
# Since the unmodelled effects landed (transmission error, hardening stiffness, link bending,
# tracker registration drift, temperature gradient; docs/scenarios.md) the truth here holds
# them too, and calibrators see a lagged noisy temperature and the declared payload only.
name: suite_dynamic_trajectory_ur5
description: UR5 on a pick-and-place path, 3 kg part on half the cycle, +4 K ambient at 15.
seed: 1301
iterations: 40
iteration_period_s: 120
cell:
  robots:
    - {id: r0, model: ur5}
poses: {program: trajectory, count: 10, per_iteration: 8, speed_scale: 1.0, cycle_payload_kg: 3.0}
disturbances:
  - {type: thermal_ramp, start: 15, delta_K: 4.0}
