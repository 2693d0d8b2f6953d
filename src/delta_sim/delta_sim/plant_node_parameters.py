"""The plant node's own parameters (besides the plant's, ``delta_sim.plant_setup``): the start
gate, the step timeouts, the auxiliary topics' rates, realtime timing and the watchdog. Pure: the
node, the interface tables and the bring-up share them. docs/interfaces.md has each in detail."""

from __future__ import annotations

from delta_protocol.watchdog import STALE_ACTIONS
from delta_ros.param_spec import ParamSpec
from delta_ros.participants import LISTENERS
from delta_ros.realtime import REALTIME_PARAMETERS
from delta_ros.schedule import SCHEDULE_SPEC

START_POSE_TOPIC = "/trajectory/start_pose"
"""The trajectory node's start pose (sensor_msgs/JointState, latched), checked at start."""

NODE_PARAMETERS = (
    ParamSpec(
        "step_timeout_s", 10.0, "lockstep: wall time to wait for a step's efforts [s]", 0.01, 3600.0
    ),
    ParamSpec(
        "resend_after_s",
        1.0,
        "lockstep: publish step 0 again if incomplete after [s]",
        0.001,
        3600.0,
    ),
    ParamSpec(
        "startup_timeout_s", 60.0, "wall time to wait for every participant [s]", 0.1, 3600.0
    ),
    ParamSpec(
        "settle_s", 0.2, "wall time between all participants matched and step 0 [s]", 0.0, 60.0
    ),
    ParamSpec(
        "discovery_s",
        1.5,
        "earliest step 0 after the plant's start, so that uncounted readers are found first [s]",
        0.0,
        60.0,
    ),
    ParamSpec("wait_for_reference", True, "wait for the trajectory node before step 0"),
    ParamSpec("trajectory_node", "trajectory", "name of the trajectory node to wait for"),
    ParamSpec(
        "start_pose_tolerance_rad",
        1e-6,
        "largest per-joint difference from the trajectory's start pose accepted at start [rad]",
        0.0,
        10.0,
    ),
    LISTENERS,
    ParamSpec(
        "aux_decimation",
        10,
        "publish /platform_pose and /plant/disturbance every this many steps [-]",
        1,
        1000000,
    ),
    ParamSpec(
        "marker_rate_hz", 20.0, "/robot_markers rate in simulated time (0: off) [Hz]", 0.0, 1000.0
    ),
    ParamSpec(
        "tf_rate_hz",
        50.0,
        "/tf rate in simulated time (0: no /robot_description, /tf_static, /tf) [Hz]",
        0.0,
        1000.0,
    ),
    ParamSpec(
        "progress_period_s", 0.0, "log progress every this much wall time (0: off) [s]", 0.0, 3600.0
    ),
    ParamSpec("timing_report", "", "realtime: write loop-timing statistics to this JSON file"),
    ParamSpec(
        "spin_margin_us",
        100.0,
        "realtime: poll for commands this long before each period starts, instead of sleeping [us]",
        0.0,
        100000.0,
    ),
    ParamSpec(
        "admit_publishers",
        "",
        "nodes (fully qualified, comma-separated) admitted on the effort topics besides "
        "/jointN/controller",
    ),
    ParamSpec(
        "command_timeout_periods",
        100,
        "realtime: periods a published state may go unanswered before the joint's command is "
        "stale [-]",
        1,
        10_000_000,
    ),
    ParamSpec(
        "stale_command_action",
        "stop",
        "realtime: on a stale command, end the run (stop), keep applying it (hold) or apply "
        "0 N m (zero)",
        choices=STALE_ACTIONS,
    ),
    SCHEDULE_SPEC,
    *REALTIME_PARAMETERS,
)
