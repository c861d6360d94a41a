# Paper environment 3: trajectory-based dynamic calibration under time-varying load. Points
# are measured along a production path at speed (inverse dynamics drives the compliance) with
# a 3 kg part carried on half of each cycle, while the shop warms up by 4 K.
# Since the unmodelled effects landed (transmission error, hardening stiffness, link bending,
# tracker registration drift, temperature gradient; docs/scenarios.md) the truth here holds
# them too, and calibrators see a lagged noisy temperature and the declared payload only.
name: dynamic_trajectory_ur5
description: UR5 on a pick-and-place path, 3 kg part on half the cycle, +4 K ambient ramp.
seed: 13
episodes: 50
iterations: 60
cell:
  robots:
    - {id: r0, model: ur5}
poses: {program: trajectory, count: 10, per_iteration: 8, speed_scale: 1.0, cycle_payload_kg: 3.0}
disturbances:
  - {type: thermal_ramp, start: 20, delta_K: 4.0}
