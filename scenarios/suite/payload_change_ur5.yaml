# Tests a product change: the UR5 picks up a 5 kg tool at iteration 20; the compliance under
# the new load moves the tool point by tenths of a millimetre, which a geometric model can only
# absorb by re-fitting (recovery is scored from the change).
# Since the unmodelled effects landed (transmission error, hardening stiffness, link bending,
# tracker registration drift, temperature gradient; docs/scenarios.md) the truth here holds
# them too, and calibrators see a lagged noisy temperature and the declared payload only.
name: suite_payload_change_ur5
description: UR5 on the grid, payload 0 -> 5 kg at iteration 20.
tags: [drift_fault]
seed: 1801
iterations: 40
cell:
  robots:
    - {id: r0, model: ur5}
poses: {program: grid, count: 64, per_iteration: 8}
disturbances:
  - {type: payload_change, start: 20, payload_kg: 5.0, robots: [r0]}
