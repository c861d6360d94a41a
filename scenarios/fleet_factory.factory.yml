# Factory-level settings of `fleetcal factory scenarios/fleet_factory.yaml` (docs/fleet.md,
# "Scheduler comparison"). Not a cell scenario: the cell lives in fleet_factory.yaml, and this
# file says how many copies of it make the factory floor and how each scheduler is configured
# (coordinator config keys, merged over `coordinator`). Every key is optional.
site: factory
cells:
  - {name: cell1, episode: 0, disturbance_shift: 0}
  - {name: cell2, episode: 1, disturbance_shift: 37}
  - {name: cell3, episode: 2, disturbance_shift: -41}
commission_iterations: 6      # everyone calibrates before the first shift (not scored)
calibration_iterations: 4     # one recalibration stops production for 4 x 5 min
tolerance_mm: 0.5             # true E_rms on the validation poses above this: out of tolerance
k_per_cell: 2                 # the overlap pairs (from reach spheres) are stricter in this cell
command_wait_s: 0.03          # wall time per iteration the robots wait for commands
coordinator:
  stale_after_s: 20.0
  scheduler: {ack_timeout_s: 1.0, calibration_timeout_s: 120.0}
  triggers: {baseline_n: 10}
  budget: {horizon_s: 28800, false_alarms: 1}   # fleet_size and sample period follow the floor
schedulers:
  none:                       # reference: never recalibrate after commissioning
    triggers: {use_limit: false, use_cusum: false, use_ewma: false, payload_change_kg: null}
  periodic:                   # scheduled maintenance every 6 h of sim time
    triggers: {use_limit: false, use_cusum: false, use_ewma: false, payload_change_kg: null,
               maintenance_period_s: 21600}
  threshold:                  # the estimated error (EWMA of the spot-check residual) over 0.4 mm
    triggers: {use_limit: true, limit_mm: 0.4, use_cusum: false, use_ewma: false,
               payload_change_kg: null}
  detector:                   # CUSUM + EWMA charts, product change, hard limit at the tolerance
    triggers: {use_limit: true, limit_mm: 0.5, use_cusum: true, use_ewma: true,
               payload_change_kg: 0.5}
  detector_coarse:            # the same, charts standardised with a 50 um sigma floor: they
    triggers: {use_limit: true, limit_mm: 0.5, use_cusum: true, use_ewma: true,   # ignore
               payload_change_kg: 0.5, sigma_floor_um: 50}   # drifts of a few tens of um
default_schedulers: [periodic, threshold, detector]
