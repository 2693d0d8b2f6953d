# Reference trajectories of the Delta platform centre (plain YAML, not ros__parameters).
# SI units. Frame: base plane z = 0, z up, platform below (z < 0). Loaded by
# delta_trajectory.config.load_trajectory(name); every key of a kind is required, an unknown
# key or an out-of-range value is refused naming it.
#
# entry_time_s: the reference leaves the start pose at rest (default: the trajectory's point at
# t = 0) and blends onto the trajectory over this time with a septic profile, so q(0) = start,
# qd(0) = qdd(0) = 0. 0 = no blend, accepted only when the trajectory starts at rest.
#
# Peaks for the RL5-1450 parameters (config/robot.yaml), truth model, 1 ms grid, after the
# entry: see the test tests/unit/test_trajectory_feasibility.py and the issue note.
trajectories:
  figure8:
    kind: figure8_helix
    description: "The paper's 8-shaped space helix: x = A sin(w t), y = B sin(2 w t), z = z0 + C sin(w t / 2)"
    entry_time_s: 1.0
    centre_m: [0.0, 0.0, -1.0]        # (x0, y0, z0) [m]
    amplitude_x_m: 0.2                # A [m]
    amplitude_y_m: 0.1                # B [m]
    amplitude_z_m: 0.05               # C [m]
    angular_frequency_rad_s: 6.283185307179586  # w [rad/s]; period 4 pi / w = 2 s
  circle:
    kind: circle
    description: "The paper's first experiment: a horizontal circle at constant speed"
    entry_time_s: 1.0
    centre_m: [0.0, 0.0, -1.0]        # (xc, yc, z0) [m]
    radius_m: 0.15                    # [m]
    period_s: 1.0                     # one revolution [s] (0.94 m/s, 5.9 m/s^2)
    phase_rad: 0.0                    # angle at t = 0 from +x [rad]
    clockwise: false                  # seen from above
  adept:
    kind: adept_cycle
    description: "Adept cycle: 25 mm up, 305 mm across, 25 mm down and back, 75 cycles/min"
    entry_time_s: 0.0                 # starts at rest at the pick point A
    centre_m: [0.0, 0.0, -1.0]        # stroke midpoint at pick/place height [m]
    stroke_m: 0.305                   # [m]
    lift_m: 0.025                     # [m]
    direction_deg: 0.0                # azimuth of A -> B [deg]
    cycle_time_s: 0.8                 # [s]; 0.6 s uses ~82 % of the 300 N m limit, 0.5 s exceeds it
    dwell_s: 0.0                      # rest at each end [s]
    vertical_time_fraction: 0.18      # share of each half's motion time per vertical leg
    profile: septic                   # quintic | septic
  p2p:
    kind: point_to_point
    description: "Rest-to-rest move across the workspace centre"
    entry_time_s: 0.0                 # starts at rest at start_m
    start_m: [-0.15, 0.0, -1.0]       # [m]
    goal_m: [0.15, 0.1, -1.1]         # [m]
    duration_s: 0.5                   # [s]
    start_time_s: 0.2                 # rest before the move [s]
    profile: septic                   # quintic | septic
  hold:
    kind: hold
    description: "Hold the workspace centre (disturbance rejection runs)"
    entry_time_s: 0.0
    point_m: [0.0, 0.0, -1.0]         # [m]
