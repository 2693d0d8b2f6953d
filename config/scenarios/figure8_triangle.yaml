# The paper's disturbance experiment: the figure-8 helix with a triangular-wave torque
# disturbance on every joint (docs/model.md 4: 10-20 % of the peak joint torque at 1-2 Hz is a
# fair stress; the figure-8 peaks near 75 N m, so 15 N m at 1.5 Hz, phases 120 deg apart).
scenario:
  name: figure8_triangle
  trajectory: figure8
  controller: ladrc
  duration_s: 5.0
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
  record: true
  output_dir: runs
