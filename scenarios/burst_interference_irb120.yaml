# Paper environment 4: burst interference. Two short bursts of heavy tracker noise, outliers
# and floor vibration hit the cell; the calibrator must not be dragged off by them.
# Since the unmodelled effects landed (transmission error, hardening stiffness, link bending,
# tracker registration drift, temperature gradient; docs/scenarios.md) the truth here holds
# them too, and calibrators see a lagged noisy temperature and the declared payload only.
name: burst_interference_irb120
description: irb120 on the workspace grid with two 3-iteration interference bursts.
seed: 14
episodes: 50
iterations: 50
cell:
  robots:
    - {id: r0, model: irb120}
poses: {program: grid, count: 64, per_iteration: 8}
disturbances:
  - {type: burst, start: 15, duration: 3, noise_factor: 20, outlier_rate: 0.2, amplitude_um: 200}
  - {type: burst, start: 32, duration: 3, noise_factor: 20, outlier_rate: 0.2, amplitude_um: 200}
