# Universal Robots UR5 (CB3), standard DH.
name: ur5
source: >-
  Universal Robots, "Parameters for calculations of kinematics and dynamics" (standard DH);
  cross-checked with ros-industrial/universal_robot ur_description/config/ur5/default_kinematics.yaml.
  Link masses: UR5e figures from UR's page, used as UR5 stand-ins.
# T_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i), theta_i = sign_i * q_i + offset_i
joints:
  - {a_m: 0.0,      alpha_deg: 90,  d_m: 0.089159, offset_deg: 0, sign: 1, limits_deg: [-360, 360]}
  - {a_m: -0.42500, alpha_deg: 0,   d_m: 0.0,      offset_deg: 0, sign: 1, limits_deg: [-360, 360]}
  - {a_m: -0.39225, alpha_deg: 0,   d_m: 0.0,      offset_deg: 0, sign: 1, limits_deg: [-360, 360]}
  - {a_m: 0.0,      alpha_deg: 90,  d_m: 0.10915,  offset_deg: 0, sign: 1, limits_deg: [-360, 360]}
  - {a_m: 0.0,      alpha_deg: -90, d_m: 0.09465,  offset_deg: 0, sign: 1, limits_deg: [-360, 360]}
  - {a_m: 0.0,      alpha_deg: 0,   d_m: 0.0823,   offset_deg: 0, sign: 1, limits_deg: [-360, 360]}
link_radii_m: [0.060, 0.054, 0.045, 0.040, 0.040, 0.035]
link_masses_kg: [3.761, 8.058, 2.846, 1.37, 1.3, 0.365]
# Elastic transmission stiffness per joint (DESIGN.md: 3e4-3e5 Nm/rad on axes 1-3, ~1e4 on the wrist).
joint_stiffness_nm_per_rad: [1.0e5, 1.0e5, 1.0e5, 2.0e4, 2.0e4, 2.0e4]
# rated joint torques (N m), for reference only: fleetcal does not limit torque
# (max_effort_nm in a robot file is rejected): [150, 150, 150, 28, 28, 28]
rated_payload_kg: 5.0
repeatability_mm: 0.1
# Measured point (tracker reflector) in the flange frame, mounted off the flange axis.
tool_point_m: [0.030, 0.020, 0.050]
# Default measurement region (box in the base frame) when a scenario does not set one.
workspace:
  center_m: [0.45, 0.0, 0.30]
  size_m: [0.40, 0.50, 0.40]
