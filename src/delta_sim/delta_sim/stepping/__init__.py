"""The plant's side of the step protocol, pure (no rclpy): the start gate
(:mod:`delta_sim.stepping.start_gate`) and the realtime step source
(:mod:`delta_sim.stepping.realtime`). docs/stepping.md describes the protocol in full."""
