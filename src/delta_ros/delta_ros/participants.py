"""The ``listeners`` parameter: the run's participants (``delta_protocol.participants``) as a
node declares them."""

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
