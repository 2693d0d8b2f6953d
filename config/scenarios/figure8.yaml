# The paper's second experiment: the 8-shaped space helix, no disturbance.
# Offline: scripts/simulate --scenario config/scenarios/figure8.yaml (PID and LADRC side by side)
# Node graph: scripts/bringup --scenario config/scenarios/figure8.yaml [--controller pid]
scenario:
  name: figure8
  trajectory: figure8          # config/trajectories.yaml
  controller: ladrc            # ladrc | pid (bring-up only; simulate runs both)
  duration_s: 5.0              # s: 1 s entry blend + two 2 s periods of the figure-8
  payload_kg: 2.0              # kg, nominal payload (the controllers are designed for it)
  mode: lockstep               # lockstep | realtime
  control_period_s: 0.001      # s (1 kHz)
  physics_substeps: 5          # RK4 substeps per period (5 kHz physics)
  disturbance: {type: none}
  model_error: {payload_scale: 1.0, b0_scale: 1.0}
  sensor: {noise_std_rad: 0.0, quantization_rad: 0.0, seed: 1}
  record: true
  output_dir: runs
