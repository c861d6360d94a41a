# Robustness: a tracker three times noisier than a Leica-class one, with 1 % outliers.
# Since the unmodelled effects landed (transmission error, hardening stiffness, link bending,
# tracker registration drift, temperature gradient; docs/scenarios.md) the truth here holds
# them too, and calibrators see a lagged noisy temperature and the declared payload only.
name: sensor_noise
description: UR5 on the grid with a 3x noisier tracker and 1 % outliers.
seed: 21
episodes: 50
iterations: 40
cell:
  robots:
    - {id: r0, model: ur5}
  tracker: {radial_um: 15, transverse_um: 30, growth_um_per_m: 18, outlier_rate: 0.01}
poses: {program: grid, count: 64, per_iteration: 8}
