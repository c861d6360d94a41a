"""Work cells: robots, kinematics, the MuJoCo twin, truth and disturbance processes, the
tracker, the FCL collision world, metrics, the scenario schema and the PettingZoo env.

Bottom layer: imports no other fleetcal package.
"""
