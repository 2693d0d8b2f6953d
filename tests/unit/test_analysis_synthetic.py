"""A synthetic run whose every metric is known in closed form, and a bag writer for it.

Used by the other test_analysis_* files (imported as a module); the tests here check that the
series really have the properties the closed forms assume, by brute force.

Grid t_k = k h, h = 1 ms, k = 0..2000; metrics window t >= 1 s (k = 1000..2000, 1001 samples).
- q = q_ref + (0, 2 mrad, 0): joint error RMS over all joints 2/sqrt(3) mrad, max 2 mrad.
- command: joint1 50 sin(2 pi 5 t), joint2 70 cos(2 pi 5 t), joint3 80 N m on [1.2, 1.5) s
  else 20 N m. Over the window: sum sin^2 = 500, sum cos^2 = 501 (10 whole periods of the
  squared wave plus the end sample k = 2000, where sin = 0, cos = 1), so
  torque RMS = sqrt((50^2 500 + 70^2 501 + 300 80^2 + 701 20^2) / (3 1001)), peak 80 N m, and
  with an 80 N m limit the saturation time is 300 samples = 0.3 s.
- injected d_i = 10 sin(2 pi 1.5 t + 2 pi i / 3); estimate = f_true/b0 + 3 N m (f_true from the
  truth model, computed here with TruthDynamics.forward_dynamics), so RMS(est - f_true/b0) = 3.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import yaml

from delta_analysis.runs import Run, resolve_info
from delta_sim.dynamics import TruthDynamics
from delta_sim.params import DEFAULT_ROBOT_YAML, load_robot_params

JOINTS = ("joint1", "joint2", "joint3")
H = 1e-3
N = 2001
SETTLE = 1.0
Q0 = np.array([0.33, 0.30, 0.36])
AMP = 0.1
OFFSET_RAD = 2e-3
LIMIT_NM = 80.0
PAYLOAD_KG = 2.0
B0 = np.array([0.5, 0.45, 0.55])
D_AMP = 10.0
BIAS_NM = 3.0

JOINT_RMS_MRAD = 2.0 / math.sqrt(3.0)
JOINT_MAX_MRAD = 2.0
TORQUE_RMS_NM = math.sqrt(
    (50.0**2 * 500 + 70.0**2 * 501 + 300 * 80.0**2 + 701 * 20.0**2) / (3 * 1001)
)
TORQUE_PEAK_NM = 80.0
SATURATION_S = 0.3

PARAMETERS = {
    "/plant": {
        "robot_config": str(DEFAULT_ROBOT_YAML),
        "payload_kg": PAYLOAD_KG,
        "mode": "lockstep",
        "control_period_s": H,
    },
    "/trajectory": {"trajectory": "figure8", "entry_time_s": SETTLE, "control_period_s": H},
    **{
        f"/{j}/controller": {
            "joint": j,
            "controller_type": "ladrc",
            "b0": float(B0[i]),
            "torque_limit_nm": LIMIT_NM,
            "control_period_s": H,
        }
        for i, j in enumerate(JOINTS)
    },
}


def series() -> dict[str, np.ndarray]:
    """The synthetic series (see the module docstring)."""
    t = np.arange(N) * H
    w = 2 * np.pi
    q_ref = Q0 + AMP * np.sin(w * t)[:, None] * np.array([1.0, -0.8, 0.6])
    qd_ref = AMP * w * np.cos(w * t)[:, None] * np.array([1.0, -0.8, 0.6])
    qdd_ref = -AMP * w * w * np.sin(w * t)[:, None] * np.array([1.0, -0.8, 0.6])
    q = q_ref + np.array([0.0, OFFSET_RAD, 0.0])
    qd = qd_ref.copy()
    command = np.empty((N, 3))
    command[:, 0] = 50.0 * np.sin(2 * np.pi * 5.0 * t)
    command[:, 1] = 70.0 * np.cos(2 * np.pi * 5.0 * t)
    k = np.arange(N)
    command[:, 2] = np.where((k >= 1200) & (k < 1500), 80.0, 20.0)
    applied = np.zeros((N, 3))
    applied[1:] = command[:-1]
    disturbance = D_AMP * np.sin(2 * np.pi * 1.5 * t[:, None] + 2 * np.pi * np.arange(3) / 3.0)
    robot = load_robot_params(DEFAULT_ROBOT_YAML).with_payload(PAYLOAD_KG)
    dyn = TruthDynamics(robot)
    total = np.array(
        [
            dyn.forward_dynamics(q[i], qd[i], applied[i] + disturbance[i]) / B0 - applied[i]
            for i in range(N)
        ]
    )
    estimate = total + BIAS_NM
    return dict(
        t=t,
        q=q,
        qd=qd,
        q_ref=q_ref,
        qd_ref=qd_ref,
        qdd_ref=qdd_ref,
        command=command,
        applied=applied,
        disturbance=disturbance,
        estimate=estimate,
        total=total,
    )


_CACHE: dict[str, dict[str, np.ndarray]] = {}


def cached_series() -> dict[str, np.ndarray]:
    if "s" not in _CACHE:
        _CACHE["s"] = series()
    return {k: v.copy() for k, v in _CACHE["s"].items()}


def synthetic_run(
    label: str = "synthetic",
    offset_scale: float = 1.0,
    with_estimate: bool = True,
    **info_overrides,
) -> Run:
    """The synthetic run as a :class:`Run` (offline form: q is the truth)."""
    s = cached_series()
    s["q"] = s["q_ref"] + (s["q"] - s["q_ref"]) * offset_scale
    if not with_estimate:
        s["estimate"][:] = np.nan
    info = resolve_info(label, "synthetic", PARAMETERS, **info_overrides)
    return Run(info=info, **{k: v for k, v in s.items() if k != "total"})


def write_params(directory: Path, parameters=None) -> Path:
    """The bring-up's parameter files (ros__parameters form) into ``directory``."""
    directory.mkdir(parents=True, exist_ok=True)
    for name, values in (parameters or PARAMETERS).items():
        path = directory / (name.strip("/").replace("/", "_") + ".yaml")
        path.write_text(yaml.safe_dump({name: {"ros__parameters": dict(values)}}))
    return directory


def bring_up_record(parameters: dict):
    """The run record the bring-up hands the recorder for a run of ``parameters``: the
    controllers labelled with their ``controller_type``, mode and duration the plant's."""
    from delta_bag.run_record import JointController, RunRecord

    plant = parameters.get("/plant", {})
    return RunRecord(
        controller_interface_version=1,
        scenario="synthetic",
        mode=plant.get("mode", "lockstep"),
        duration_s=plant.get("duration_s", 0.0),
        controllers={
            j: JointController(
                label=parameters[f"/{j}/controller"]["controller_type"],
                kind="ours",
                node=f"/{j}/controller",
                package="delta_ladrc",
                executable="controllers",
            )
            for j in JOINTS
        },
        parameters=parameters,
    )


def write_bag(
    path: Path,
    s: dict[str, np.ndarray],
    *,
    eso: bool = True,
    drop: frozenset = frozenset(),
    repeat: frozenset = frozenset(),
    without_reference: bool = False,
    applied: tuple = (),
    foreign: tuple = (),
    run_end: tuple = (),
    parameter_events: tuple = (),
    parameters: dict | None = None,
    announcements: dict | None = None,
) -> Path:
    """Serialise the series as the node graph's messages into a bag at ``path``.

    ``parameters``: node -> parameters, written as the bring-up's run record in the bag
    (:func:`bring_up_record`). ``announcements``: node -> parameters, written as the nodes'
    announcements on /run/parameters at t = 0 (delta_ros.params), with no record.

    ``drop`` / ``repeat``: (step, joint index) pairs whose effort is left out / sent twice.
    ``applied``: (step, node, {name: value}) written to /parameter_applied at that step.
    ``foreign``: (step, joint index, effort) written as a second effort of that step (an
    intruder's). ``run_end``: (reason, message[, steps]) written to /plant/run_end after the last
    step. ``parameter_events``: (step, node, [declared name, ...], {changed name: value})
    written to /parameter_events at that step.
    """
    from builtin_interfaces.msg import Time
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from delta_bag import BagWriter, QosProfile

    topics = {
        "/clock": "rosgraph_msgs/msg/Clock",
        "/joint_states": "sensor_msgs/msg/JointState",
        "/plant/disturbance": "sensor_msgs/msg/JointState",
        **{f"/{j}/effort_command": "sensor_msgs/msg/JointState" for j in JOINTS},
    }
    if not without_reference:
        topics["/joint_reference"] = "trajectory_msgs/msg/JointTrajectory"
    if run_end:
        topics["/plant/run_end"] = "diagnostic_msgs/msg/DiagnosticStatus"
    if eso:
        topics.update({f"/{j}/eso_state": "sensor_msgs/msg/JointState" for j in JOINTS})
    if applied or parameter_events:
        from rcl_interfaces.msg import ParameterEvent
        from rclpy.parameter import Parameter
    if applied:
        topics["/parameter_applied"] = "rcl_interfaces/msg/ParameterEvent"
    if parameter_events:
        topics["/parameter_events"] = "rcl_interfaces/msg/ParameterEvent"
    if announcements:
        from rcl_interfaces.msg import ParameterEvent
        from rclpy.parameter import Parameter

        topics["/run/parameters"] = "rcl_interfaces/msg/ParameterEvent"
    custom_data = bring_up_record(parameters).custom_data() if parameters else None

    def floats(row):
        return [float(v) for v in row]

    with BagWriter(path, custom_data=custom_data) as bag:
        for name, type_name in topics.items():
            bag.add_topic(name, type_name, [QosProfile()])
        for node, values in (announcements or {}).items():
            event = ParameterEvent(node=node)
            event.new_parameters = [
                Parameter(n, value=v).to_parameter_msg() for n, v in values.items()
            ]
            bag.write("/run/parameters", serialize_message(event), 0)
        for k, tk in enumerate(s["t"]):
            ns = int(round(tk * 1e9))
            stamp = Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)

            def put(topic, msg, ns=ns):
                bag.write(topic, serialize_message(msg), ns)

            put("/clock", Clock(clock=stamp))
            state = JointState(
                name=list(JOINTS),
                position=floats(s["q"][k]),
                velocity=floats(s["qd"][k]),
                effort=floats(s["applied"][k]),
            )
            state.header.stamp = stamp
            put("/joint_states", state)
            if not without_reference:
                ref = JointTrajectory(
                    joint_names=list(JOINTS),
                    points=[
                        JointTrajectoryPoint(
                            positions=floats(s["q_ref"][k]),
                            velocities=floats(s["qd_ref"][k]),
                            accelerations=floats(s["qdd_ref"][k]),
                        )
                    ],
                )
                ref.header.stamp = stamp
                put("/joint_reference", ref)
            for i, j in enumerate(JOINTS):
                if (k, i) not in drop:
                    effort = JointState(name=[j], effort=[float(s["command"][k, i])])
                    effort.header.stamp = stamp
                    put(f"/{j}/effort_command", effort)
                    if (k, i) in repeat:
                        put(f"/{j}/effort_command", effort)
                for step, index, value in foreign:
                    if (step, index) == (k, i):
                        other = JointState(name=[j], effort=[float(value)])
                        other.header.stamp = stamp
                        put(f"/{j}/effort_command", other)
                if eso:
                    z = JointState(
                        name=[j],
                        position=[float(s["q"][k, i])],
                        velocity=[0.0],
                        effort=[float(s["estimate"][k, i])],
                    )
                    z.header.stamp = stamp
                    put(f"/{j}/eso_state", z)
            dist = JointState(name=list(JOINTS), effort=floats(s["disturbance"][k]))
            dist.header.stamp = stamp
            put("/plant/disturbance", dist)
            for step, node, changes in applied:
                if step == k:
                    event = ParameterEvent(stamp=stamp, node=node)
                    event.changed_parameters = [
                        Parameter(n, value=v).to_parameter_msg() for n, v in changes.items()
                    ]
                    put("/parameter_applied", event)
            for step, node, declared, changed in parameter_events:
                if step == k:
                    event = ParameterEvent(stamp=stamp, node=node)
                    event.new_parameters = [
                        Parameter(n, value=False).to_parameter_msg() for n in declared
                    ]
                    event.changed_parameters = [
                        Parameter(n, value=v).to_parameter_msg() for n, v in changed.items()
                    ]
                    put("/parameter_events", event)
        if run_end:
            from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

            reason, message, *steps = run_end
            status = DiagnosticStatus(level=DiagnosticStatus.ERROR, name="plant", message=message)
            status.values = [KeyValue(key="reason", value=reason)]
            if steps:  # the plant's last step, as the plant announces it
                status.values.append(KeyValue(key="steps", value=str(steps[0])))
            bag.write("/plant/run_end", serialize_message(status), ns + 1)
    return path


# ------------------------------------------------------------------ the builder's own claims
def test_window_sums_of_the_torque_sines_by_brute_force():
    s2 = sum(math.sin(2 * math.pi * 5.0 * k * H) ** 2 for k in range(1000, 2001))
    c2 = sum(math.cos(2 * math.pi * 5.0 * k * H) ** 2 for k in range(1000, 2001))
    assert abs(s2 - 500.0) < 1e-9 and abs(c2 - 501.0) < 1e-9


def test_series_properties():
    s = cached_series()
    window = s["t"] >= SETTLE - 1e-12
    assert np.count_nonzero(window) == 1001
    assert np.count_nonzero(s["command"][window, 2] == 80.0) == 300
    assert np.max(np.abs(s["command"][:, :2])) < LIMIT_NM
    assert np.array_equal(s["q"][:, [0, 2]], s["q_ref"][:, [0, 2]])
    np.testing.assert_allclose(s["q"][:, 1] - s["q_ref"][:, 1], OFFSET_RAD, rtol=0, atol=1e-15)
