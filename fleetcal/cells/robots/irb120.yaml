# ABB IRB 120-3/0.58, standard DH derived from the ROS-Industrial URDF.
name: irb120
source: >-
  ros-industrial/abb abb_irb120_support/urdf/irb120_3_58_macro.xacro (joint origins z 0.29,
  z 0.27, z 0.07, x 0.302, x 0.072; final frame tool0), converted to standard DH and checked
  numerically (shared/reference/robots.md). Masses from the same URDF's inertial blocks (rounded).
joints:
  - {a_m: 0.0,   alpha_deg: -90, d_m: 0.290, offset_deg: 0,   sign: 1, limits_deg: [-165, 165]}
  - {a_m: 0.270, alpha_deg: 0,   d_m: 0.0,   offset_deg: -90, sign: 1, limits_deg: [-110, 110]}
  - {a_m: 0.070, alpha_deg: -90, d_m: 0.0,   offset_deg: 0,   sign: 1, limits_deg: [-110, 70]}
  - {a_m: 0.0,   alpha_deg: 90,  d_m: 0.302, offset_deg: 0,   sign: 1, limits_deg: [-160, 160]}
  - {a_m: 0.0,   alpha_deg: -90, d_m: 0.0,   offset_deg: 0,   sign: 1, limits_deg: [-120, 120]}
  - {a_m: 0.0,   alpha_deg: 0,   d_m: 0.072, offset_deg: 180, sign: 1, limits_deg: [-400, 400]}
link_radii_m: [0.065, 0.050, 0.045, 0.040, 0.035, 0.025]
link_masses_kg: [3.067, 3.909, 2.944, 1.328, 0.547, 0.013]
joint_stiffness_nm_per_rad: [8.0e4, 8.0e4, 6.0e4, 1.0e4, 1.0e4, 1.0e4]
# rated joint torques (N m), for reference only: fleetcal does not limit torque
# (max_effort_nm in a robot file is rejected): [50, 50, 30, 8, 8, 4]
rated_payload_kg: 3.0
repeatability_mm: 0.01
tool_point_m: [0.025, 0.015, 0.040]
workspace:
  center_m: [0.40, 0.0, 0.45]
  size_m: [0.20, 0.30, 0.25]
