# The industry's pick-and-place benchmark: Adept cycles (25 mm up, 305 mm across, 25 mm down,
# and back) at the cycle time of config/trajectories.yaml.
scenario:
  name: adept
  trajectory: adept
  controller: ladrc
  duration_s: 3.2              # s: four 0.8 s cycles
  payload_kg: 2.0              # kg, nominal payload (the controllers are designed for it)
  mode: lockstep
  control_period_s: 0.001
  physics_substeps: 5
  disturbance: {type: none}
  model_error: {payload_scale: 1.0, b0_scale: 1.0}
  sensor: {noise_std_rad: 0.0, quantization_rad: 0.0, seed: 1}
  record: true
  output_dir: runs
