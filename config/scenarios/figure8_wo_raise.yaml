# Live tuning as a schedule: the disturbed figure-8 (figure8_triangle) with every joint's LADRC
# observer bandwidth raised from 200 to 500 rad/s at t = 3 s (w_o h = 0.5 at h = 1 ms).
# parameter_changes take effect at the first control step at or after time_s, in the node graph
# (each node applies its own schedule) and offline alike; README "Tuning a running graph".
scenario:
  name: figure8_wo_raise
  trajectory: figure8
  controller: ladrc
  duration_s: 6.0
  payload_kg: 2.0              # kg, nominal payload (the controllers are designed for it)
  mode: lockstep
  control_period_s: 0.001
  physics_substeps: 5
  disturbance:
    type: triangle
    amplitude_nm: [15.0, 15.0, 15.0]        # N m, per joint
    frequency_hz: 1.5                       # Hz
    phase_rad: [0.0, 2.0943951, 4.1887902]  # rad, per joint
  model_error: {payload_scale: 1.0, b0_scale: 1.0}
  sensor: {noise_std_rad: 0.0, quantization_rad: 0.0, seed: 1}
  parameter_changes:
    - {time_s: 3.0, node: /joint1/controller, parameter: observer_bandwidth_rad_s, value: 500.0}
    - {time_s: 3.0, node: /joint2/controller, parameter: observer_bandwidth_rad_s, value: 500.0}
    - {time_s: 3.0, node: /joint3/controller, parameter: observer_bandwidth_rad_s, value: 500.0}
  record: true
  output_dir: runs
