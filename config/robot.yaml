# Delta robot parameters (plain YAML, not ros__parameters). SI units throughout.
# Default set: Autonox RL5-1450 (3-axis), from CAD data published in a public Delta-robot
# identification repository (see docs/model.md section 3). Conventions: base plane z = 0,
# z up, platform below; theta_i = 0 horizontal upper arm, theta_i > 0 arm down.
# Every key is required; an unknown key is an error. Loaded by delta_sim.params.load_robot_params.
robot:
  # geometry
  base_radius_m: 0.330              # R [m]
  platform_radius_m: 0.125          # r [m]
  upper_arm_length_m: 0.420         # L [m]
  forearm_length_m: 1.055           # l [m]
  # masses and inertias (per chain where it applies)
  upper_arm_mass_kg: 3.696          # one upper arm [kg]
  upper_arm_com_m: 0.2463           # axis to arm centre of mass [m]
  upper_arm_inertia_com_kgm2: 0.0654  # arm inertia about its centre of mass [kg m^2]
  forearm_mass_kg: 1.05             # both bars of one parallelogram, 2 x 0.525 [kg]
  elbow_mass_kg: 0.226              # elbow parts [kg]
  platform_mass_kg: 2.916           # moving platform without payload [kg]
  payload_mass_kg: 0.0              # carried payload [kg]; use RobotParams.with_payload(kg)
  # drive train
  gear_ratio: 55.0                  # N [-]
  motor_side_inertia_kgm2: 2.07e-4  # rotor + gearbox, motor side [kg m^2]
  # joint friction, arm side (not in the CAD data: plausible values for a 55:1 gearbox)
  viscous_friction_nms_per_rad: 1.0 # F_v [N m s/rad]
  coulomb_friction_nm: 3.0          # F_c [N m]
  friction_smoothing_rad_s: 0.05    # v_s in F_c tanh(qd / v_s) [rad/s]
  # limits and environment
  torque_limit_nm: 300.0            # |tau| per joint, arm side [N m]
  gravity_m_s2: 9.81                # g along -z [m/s^2]
  joint_min_rad: -0.6981317         # -40 deg
  joint_max_rad: 1.3962634          # +80 deg
