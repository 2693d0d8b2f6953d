# The circle with the same triangular-wave disturbance as figure8_triangle.
scenario:
  name: circle_triangle
  trajectory: circle
  controller: ladrc
  duration_s: 4.0
  payload_kg: 2.0              # kg, nominal payload (the controllers are designed for it)
  mode: lockstep
  control_period_s: 0.001
  physics_substeps: 5
  disturbance:
    type: triangle
    amplitude_nm: [15.0, 15.0, 15.0]
    frequency_hz: 1.5
    phase_rad: [0.0, 2.0943951, 4.1887902]
  model_error: {payload_scale: 1.0, b0_scale: 1.0}
  sensor: {noise_std_rad: 0.0, quantization_rad: 0.0, seed: 1}
  record: true
  output_dir: runs
