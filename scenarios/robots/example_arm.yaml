# A user-described 6-axis arm (here a generic 0.8 m-reach arm), used by custom_robot.yaml.
# Same format as the built-in robots: standard DH, limits, link data, stiffness.
name: example_arm
source: Illustrative arm for the robot-file format; not a real product.
joints:
  - {a_m: 0.05,  alpha_deg: -90, d_m: 0.33,  offset_deg: 0,   sign: 1, limits_deg: [-170, 170]}
  - {a_m: 0.33,  alpha_deg: 0,   d_m: 0.0,   offset_deg: -90, sign: 1, limits_deg: [-120, 120]}
  - {a_m: 0.035, alpha_deg: -90, d_m: 0.0,   offset_deg: 0,   sign: 1, limits_deg: [-150, 80]}
  - {a_m: 0.0,   alpha_deg: 90,  d_m: 0.335, offset_deg: 0,   sign: 1, limits_deg: [-180, 180]}
  - {a_m: 0.0,   alpha_deg: -90, d_m: 0.0,   offset_deg: 0,   sign: 1, limits_deg: [-120, 120]}
  - {a_m: 0.0,   alpha_deg: 0,   d_m: 0.08,  offset_deg: 0,   sign: 1, limits_deg: [-360, 360]}
link_radii_m: [0.07, 0.06, 0.05, 0.045, 0.04, 0.03]
link_masses_kg: [5.0, 6.0, 3.0, 1.5, 1.0, 0.3]
joint_stiffness_nm_per_rad: [1.5e5, 1.5e5, 1.0e5, 2.0e4, 2.0e4, 1.5e4]
rated_payload_kg: 6.0
repeatability_mm: 0.03
tool_point_m: [0.03, 0.02, 0.05]
workspace:
  center_m: [0.5, 0.0, 0.4]
  size_m: [0.3, 0.4, 0.3]
