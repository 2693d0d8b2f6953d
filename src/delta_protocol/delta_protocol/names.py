"""The controller interface's version and the graph's names: one home for each name.

docs/controller_interface.md is the contract (topics, types, fields, QoS, stamps, start-up,
re-sends, the realtime budget, what each wrong answer gets, the end of the run). Its version is
an integer, raised whenever a controller written against the previous version could fail
against the new one (a topic, a field, a rule). The plant declares the version it speaks as the
read-only parameter ``controller_interface_version``; the bring-up writes it into the run record
and the recorder into the bag (``delta_bag.run_record``).

The node and topic names below are the ones that contract names; every module spells a name of
the graph through this module. Pure: no rclpy.
"""

CONTROLLER_INTERFACE_VERSION = 1
"""The version of docs/controller_interface.md this build of the plant speaks."""

CONTROLLER_INTERFACE_PARAMETER = "controller_interface_version"
"""Name of the plant's read-only parameter holding :data:`CONTROLLER_INTERFACE_VERSION`."""

# ---- joints and nodes ----------------------------------------------------------------
JOINTS = ("joint1", "joint2", "joint3")  # the joints, in chain order (chains at 0, 120, 240 deg)
PLANT = "/plant"  # the plant node (publishes the state, the clock and the run's end)
TRAJECTORY = "/trajectory"  # the trajectory node (publishes the reference)
CONTROLLER_NAME = "controller"  # a joint's controller node's name, in namespace /<joint>
CONTROLLER_FQN_PATTERN = "/jointN/controller"  # the controllers' nodes, as the docs name them
RECORDER = "/recorder"  # the bag recorder node
LIVE_VIEW = "/live_view"  # the Foxglove live-view node


def controller_fqn(joint: str) -> str:
    """Fully qualified name of a joint's controller node, e.g. ``/joint1/controller``."""
    return f"/{joint}/{CONTROLLER_NAME}"


# ---- topics --------------------------------------------------------------------------
CLOCK_TOPIC = "/clock"  # the plant's simulated time
STATE_TOPIC = "/joint_states"  # the plant's measured joint state, one message per step
REFERENCE_TOPIC = "/joint_reference"  # the trajectory's joint reference
PLATFORM_REFERENCE_TOPIC = "/platform_reference"  # the trajectory's platform reference point
PLATFORM_POSE_TOPIC = "/platform_pose"  # the plant's platform position
DISTURBANCE_TOPIC = "/plant/disturbance"  # the disturbance torque the plant applied
RUN_END_TOPIC = "/plant/run_end"  # the plant's end-of-run announcement (DiagnosticStatus)
START_POSE_TOPIC = "/trajectory/start_pose"  # the trajectory's start pose, for the plant
APPLIED_TOPIC = "/parameter_applied"  # live parameter changes, with the step they took effect
RECORDER_STATUS_TOPIC = "/recorder/status"  # each recorder's messages received, per topic
DIAGNOSTICS_TOPIC = "/diagnostics"  # the nodes' diagnostics
PARAMETER_EVENTS_TOPIC = "/parameter_events"  # ROS's parameter events
PARAMETERS_TOPIC = "/run/parameters"  # every node's parameters, announced once (latched)
ROBOT_DESCRIPTION_TOPIC = "/robot_description"  # the URDF (latched)
TF_TOPIC = "/tf"  # the links' moving transforms
TF_STATIC_TOPIC = "/tf_static"  # the links' fixed transforms (latched)
ROBOT_MARKERS_TOPIC = "/robot_markers"  # the plant's markers for the 3-D views
EFFORT_TOPIC_PATTERN = "/jointN/effort_command"  # the controllers' commands, as the docs name them
ESO_TOPIC_PATTERN = "/jointN/eso_state"  # the observers' states, as the docs name them


def effort_topic(joint: str) -> str:
    """The joint's effort-command topic, e.g. ``/joint1/effort_command``."""
    return f"/{joint}/effort_command"


def eso_topic(joint: str) -> str:
    """The joint's observer-state topic, e.g. ``/joint1/eso_state``."""
    return f"/{joint}/eso_state"
