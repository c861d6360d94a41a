# Paper environment 3 on the IRB 120: production path with a 1.5 kg part on half the cycle.
# Since the unmodelled effects landed (transmission error, hardening stiffness, link bending,
# tracker registration drift, temperature gradient; docs/scenarios.md) the truth here holds
# them too, and calibrators see a lagged noisy temperature and the declared payload only.
name: dynamic_trajectory_irb120
description: IRB 120 on a pick-and-place path, 1.5 kg part on half the cycle, +4 K ambient ramp.
seed: 13
episodes: 50
iterations: 60
cell:
  robots:
    - {id: r0, model: irb120}
poses: {program: trajectory, count: 10, per_iteration: 8, speed_scale: 1.0, cycle_payload_kg: 1.5}
disturbances:
  - {type: thermal_ramp, start: 20, delta_K: 4.0}
