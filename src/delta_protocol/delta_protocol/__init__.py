"""How a run starts, steps and ends: the step protocol of the Delta graph, without ROS.

The nodes (``delta_sim.plant_node``, ``delta_ladrc.controller_node``,
``delta_trajectory.trajectory_node``, ``delta_bag.recorder_node``) are adapters: they feed these
objects what they receive and publish what the objects decide. In the order of a run:

- :mod:`~delta_protocol.names`: the graph's node and topic names, the interface version;
- :mod:`~delta_protocol.participants`: who takes part (the graph's own nodes and ``listeners``)
  and which readers each publisher waits for;
- :mod:`~delta_protocol.start_gate`: who must be connected before step 0, the start pose;
- :mod:`~delta_protocol.recorders`: what the recorders must have heard of step 0, what a
  recorder tells the plant and when it closes its bag;
- :mod:`~delta_protocol.lockstep`: lockstep steps (step k once every joint answered state k),
  and which answers are repeats or wrong stamps;
- :mod:`~delta_protocol.pairing`: the controller's side, a state and a reference per stamp;
- :mod:`~delta_protocol.realtime`: realtime periods (the newest admitted command of a published
  state, zero-order hold), with :mod:`~delta_protocol.watchdog` and
  :mod:`~delta_protocol.timing`;
- :mod:`~delta_protocol.run_end` and :mod:`~delta_protocol.exit_codes`: the run end, its
  reasons and exit codes.

docs/stepping.md describes the protocol in full.
"""
