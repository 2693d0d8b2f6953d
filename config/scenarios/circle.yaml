# The paper's first experiment: a horizontal circle, no disturbance.
scenario:
  name: circle
  trajectory: circle
  controller: ladrc
  duration_s: 4.0              # s: 1 s entry + three revolutions
  payload_kg: 2.0              # kg, nominal payload (the controllers are designed for it)
  mode: lockstep
  control_period_s: 0.001
  physics_substeps: 5
  disturbance: {type: none}
  model_error: {payload_scale: 1.0, b0_scale: 1.0}
  sensor: {noise_std_rad: 0.0, quantization_rad: 0.0, seed: 1}
  record: true
  output_dir: runs
