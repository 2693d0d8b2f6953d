# The figure-8 helix with the three controllers on a second (emulated) host: Linux network
# namespaces joined by a 1 ms link (one way; 2 ms round trip), DDS over UDP across it
# (delta_bringup.netns; README "Controllers on another host"). Needs root.
# Node graph: scripts/bringup --scenario figure8_remote_realtime [--controller pid]
scenario:
  name: figure8_remote_realtime
  trajectory: figure8          # config/trajectories.yaml
  controller: ladrc            # ladrc | pid (bring-up only; simulate runs both)
  duration_s: 5.0              # s: 1 s entry blend + two 2 s periods of the figure-8
  payload_kg: 2.0              # kg, nominal payload (the controllers are designed for it)
  mode: realtime               # realtime: the link delays every command (command age, misses)
  control_period_s: 0.001      # s (1 kHz)
  physics_substeps: 5          # RK4 substeps per period (5 kHz physics)
  disturbance: {type: none}
  model_error: {payload_scale: 1.0, b0_scale: 1.0}
  sensor: {noise_std_rad: 0.0, quantization_rad: 0.0, seed: 1}
  network:
    delay_ms: 1.0              # ms, one-way delay of every frame, each direction
    jitter_ms: 0.0             # ms, standard deviation of the delay (normal, cut at 0)
    loss_percent: 0.0          # %, frames dropped (seeded)
    seed: 1
    remote: [joint1_controller, joint2_controller, joint3_controller]
  record: true
  output_dir: runs
