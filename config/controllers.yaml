# Joint controllers of the RL5-1450 Delta, one block per node /jointN/controller
# (ros__parameters form; names and ranges: delta_ladrc.factory.CONTROLLER_PARAMETERS).
# The bring-up (delta_bringup.compose) overrides joint, controller_type and control_period_s
# from the scenario, and resolves b0: 0.0 to 1/M_ii of the nominal (lumped) model at the start pose.
#
# Why these defaults (h = 1 ms; check any change with `ros2 run delta_ladrc tune`):
# - Plant: over z in [-1.2, -0.9] m, M_ii ~ 1.8-2.4 kg m^2, so b0 = 1/M_ii ~ 0.42-0.56
#   rad/s^2 per N m (docs/model.md 3); with b0 taken at one pose the true-to-nominal gain ratio
#   k0/b0 stays within ~0.75-1.35 over the workspace.
# - controller_bandwidth_rad_s = 40 (w_c h = 0.04): ~6 Hz closed loop, well above the 1 Hz
#   figure-8 (the reference acceleration is fed forward), while a 0.1 rad error asks
#   kp e / b0 ~ 154/0.45 ~ 340 N m, i.e. about the torque limit, not far beyond it.
# - observer_bandwidth_rad_s = 200 = 5 w_c (w_o h = 0.2 < 0.5): the continuous loop has
#   PM 41 deg, Ms 1.62, crossover 2.74 w_c = 109 rad/s; it stays stable for
#   k0/b0 in (0.17, 5.1) continuous and (0.18, 3.2) sampled with one sample of input delay,
#   far wider than the ~0.75-1.35 the pose dependence of M_ii produces; with that delay the
#   sampled loop only goes unstable near w_o h = 1.28 (tune: --delay).
#   A triple observer pole at 200 rad/s settles the disturbance estimate in ~7.5/w_o = 38 ms.
# - gains: discrete puts the controller poles exactly at exp(-w_c h) for the sampled loop.
# - torque_limit_nm = 300: a fast 305 mm stroke in 0.2 s peaks near 230 N m; the static holding
#   torque is ~19 N m. rate_limit_nm_s = 0: no rate limit by default.
# - z3_limit_factor = 2: |z3| <= 2 b0 torque_limit, i.e. an equivalent disturbance up to twice the
#   actuator's authority is estimated linearly; beyond it the actuator could not cancel it anyway.
# - PID baseline at the same w_c, matched on J_n = 1/b0: three poles at -w_c, derivative filter
#   Tf = 1/(10 w_c) = 2.5 ms (0 = this default) with its pole at -7 w_c. It gets the same
#   reference information as LADRC's law (velocity: D acts on rdot - ydot; acceleration:
#   + J_n rddot), so the comparison is of feedback and disturbance rejection, not of who sees
#   more of the reference. Offline, figure8: plain PID (both feedforwards off) 22 mm rms,
#   velocity only 3.1 mm, both 0.57 mm; LADRC 0.42 mm (7.8 mm with the paper's law, no rddot).

/joint1/controller:
  ros__parameters:
    joint: joint1
    controller_type: ladrc              # ladrc | pid
    control_period_s: 0.001             # h [s]
    controller_bandwidth_rad_s: 40.0    # w_c [rad/s]
    observer_bandwidth_rad_s: 200.0     # w_o [rad/s] (LADRC)
    b0: 0.0                             # [rad/s^2 per N m]; 0: 1/M_ii from the nominal model
    gains: discrete                     # discrete | quasi_continuous (LADRC)
    acceleration_feedforward: true      # LADRC: + rddot in the law (false: the paper's law)
    z3_limit_factor: 2.0                # LADRC: |z3| <= factor b0 torque_limit [-]
    torque_limit_nm: 300.0              # |u| [N m]
    rate_limit_nm_s: 0.0                # |du/dt| [N m/s]; 0: none
    pid_tuning: matched                 # matched (at w_c on J_n = 1/b0) | manual
    pid_kp_nm_rad: 0.0                  # manual only [N m/rad]
    pid_ki_nm_rad_s: 0.0                # manual only [N m/(rad s)]
    pid_kd_nm_s_rad: 0.0                # manual only [N m s/rad]
    pid_derivative_filter_time_s: 0.0   # Tf [s]; 0 with matched: 1/(10 w_c)
    pid_velocity_feedforward: true      # PID: D on (rdot - ydot) (off: on -ydot only)
    pid_acceleration_feedforward: true  # PID: + J_n rddot (both off: plain PID)

/joint2/controller:
  ros__parameters:
    joint: joint2
    controller_type: ladrc
    control_period_s: 0.001
    controller_bandwidth_rad_s: 40.0
    observer_bandwidth_rad_s: 200.0
    b0: 0.0
    gains: discrete
    acceleration_feedforward: true
    z3_limit_factor: 2.0
    torque_limit_nm: 300.0
    rate_limit_nm_s: 0.0
    pid_tuning: matched
    pid_kp_nm_rad: 0.0
    pid_ki_nm_rad_s: 0.0
    pid_kd_nm_s_rad: 0.0
    pid_derivative_filter_time_s: 0.0
    pid_velocity_feedforward: true
    pid_acceleration_feedforward: true

/joint3/controller:
  ros__parameters:
    joint: joint3
    controller_type: ladrc
    control_period_s: 0.001
    controller_bandwidth_rad_s: 40.0
    observer_bandwidth_rad_s: 200.0
    b0: 0.0
    gains: discrete
    acceleration_feedforward: true
    z3_limit_factor: 2.0
    torque_limit_nm: 300.0
    rate_limit_nm_s: 0.0
    pid_tuning: matched
    pid_kp_nm_rad: 0.0
    pid_ki_nm_rad_s: 0.0
    pid_kd_nm_s_rad: 0.0
    pid_derivative_filter_time_s: 0.0
    pid_velocity_feedforward: true
    pid_acceleration_feedforward: true
