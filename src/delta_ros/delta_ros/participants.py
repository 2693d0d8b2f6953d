"""Who takes part in a run, as far as a node must know: the graph's own nodes, plus ``listeners``.

The graph's own nodes are fixed (the plant, the trajectory node, one controller per joint), so
each publisher knows whom to wait for among them. What it cannot know is how many further
nodes must hear every message from step 0: recorders, a test's probe. That is the run's one
handshake value, ``listeners``, the same on every node:

- the plant waits until /joint_states has matched the controllers plus ``listeners``, every
  effort topic ``listeners`` subscribers besides itself, and each auxiliary topic and /clock
  ``listeners`` (plus the trajectory node on /clock);
- the trajectory node until /joint_reference has matched the controllers plus ``listeners``
  and /platform_reference ``listeners``;
- a controller until its effort topic has matched the plant plus ``listeners`` and its
  eso_state ``listeners``.

A listener therefore subscribes to every topic of the graph, as a recorder does. Readers
nobody counted (a recorder started by hand) are waited for once discovered
(``delta_ros.qos.volatile_readers``); the plant's ``discovery_s`` gives them time to be.
"""

from __future__ import annotations

from delta_ros.param_spec import ParamSpec

LISTENERS = ParamSpec(
    "listeners",
    0,
    "nodes besides the graph's own (recorders) that must hear every message from step 0 [-]",
    0,
    100,
)
"""The ``listeners`` parameter, declared alike by the plant, the trajectory and controllers."""
