# Robustness: product change. The UR5 picks up a 5 kg tool at iteration 20; the compliance
# under the new load moves the tool point by tenths of a millimetre.
# Since the unmodelled effects landed (transmission error, hardening stiffness, link bending,
# tracker registration drift, temperature gradient; docs/scenarios.md) the truth here holds
# them too, and calibrators see a lagged noisy temperature and the declared payload only.
name: payload_change
description: UR5 on the grid, payload 0 -> 5 kg at iteration 20.
seed: 23
episodes: 50
iterations: 50
cell:
  robots:
    - {id: r0, model: ur5}
poses: {program: grid, count: 64, per_iteration: 8}
disturbances:
  - {type: payload_change, start: 20, payload_kg: 5.0, robots: [r0]}
