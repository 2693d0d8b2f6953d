"""One joint controller from a flat parameter mapping: the controller node's parameter table.

The node declares ``CONTROLLER_PARAMETERS`` as ROS parameters (``config/controllers.yaml`` holds
them in ros__parameters form per /jointN/controller); the offline closed loop calls
``build_controller`` with the same values, so both run the same controller.

``controller_type`` picks LADRC or PID. ``b0`` must be positive here: "from the nominal model"
(``b0: 0.0`` in controllers.yaml) is resolved by the composition layer (delta_bringup.compose),
which has the robot model; delta_ladrc itself knows no robot.
PID gains are either placed at the matched bandwidth on J_n = 1/b0 (``pid_tuning: matched``, the
fair baseline of docs/model.md section 5) or given (``pid_tuning: manual``).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from delta_ladrc.errors import ConfigError
from delta_ladrc.ladrc import GAINS_MODES, Ladrc, LadrcParams
from delta_ladrc.pid import Pid, PidParams
from delta_ladrc.tuning import nominal_loop_radius
from delta_ros.param_spec import ParamSpec, resolve

CONTROLLER_TYPES = ("ladrc", "pid")


CONTROLLER_PARAMETERS = (
    ParamSpec("joint", "joint1", "joint this controller drives (name in /joint_states)"),
    ParamSpec("controller_type", "ladrc", "control law", choices=CONTROLLER_TYPES),
    ParamSpec("control_period_s", 0.001, "sample time h [s]", 1e-5, 0.1),
    ParamSpec("torque_limit_nm", 300.0, "command magnitude limit [N m]", 1e-3, 1e5, tunable=True),
    ParamSpec(
        "rate_limit_nm_s", 0.0, "command rate limit (0: none) [N m/s]", 0.0, 1e9, tunable=True
    ),
    ParamSpec(
        "controller_bandwidth_rad_s",
        40.0,
        "w_c, closed-loop bandwidth [rad/s]",
        1e-3,
        1e5,
        tunable=True,
    ),
    ParamSpec(
        "observer_bandwidth_rad_s",
        200.0,
        "w_o, LADRC observer bandwidth [rad/s]",
        1e-3,
        1e6,
        tunable=True,
    ),
    ParamSpec(
        "b0",
        0.0,
        "input gain 1/M_ii [rad/s^2 per N m]; 0: from the nominal model (resolved by the bring-up)",
        0.0,
        1e6,
        tunable=True,
    ),
    ParamSpec("gains", "discrete", "LADRC gain formula", choices=GAINS_MODES, tunable=True),
    ParamSpec(
        "acceleration_feedforward",
        True,
        "LADRC: add the reference acceleration to the law (false: the paper's law)",
        tunable=True,
    ),
    ParamSpec(
        "z3_limit_factor", 2.0, "LADRC: |z3| <= factor b0 torque_limit [-]", 1.0, 1e6, tunable=True
    ),
    ParamSpec(
        "pid_tuning",
        "matched",
        "PID gains: placed at w_c on J_n = 1/b0, or given",
        choices=("matched", "manual"),
        tunable=True,
    ),
    ParamSpec(
        "pid_kp_nm_rad", 0.0, "PID (manual) proportional gain [N m/rad]", 0.0, 1e9, tunable=True
    ),
    ParamSpec(
        "pid_ki_nm_rad_s", 0.0, "PID (manual) integral gain [N m/(rad s)]", 0.0, 1e12, tunable=True
    ),
    ParamSpec(
        "pid_kd_nm_s_rad", 0.0, "PID (manual) derivative gain [N m s/rad]", 0.0, 1e6, tunable=True
    ),
    ParamSpec(
        "pid_derivative_filter_time_s",
        0.0,
        "PID derivative filter Tf (0 with matched tuning: 1/(10 w_c)) [s]",
        0.0,
        10.0,
        tunable=True,
    ),
    ParamSpec(
        "pid_velocity_feedforward",
        True,
        "PID: derivative acts on (rdot - ydot) instead of -ydot (the reference "
        "velocity LADRC's law also uses)",
        tunable=True,
    ),
    ParamSpec(
        "pid_acceleration_feedforward",
        True,
        "PID: add J_n times the reference acceleration (LADRC's law adds rddot)",
        tunable=True,
    ),
    ParamSpec(
        "nominal_plant_gain",
        0.0,
        "nominal plant gain k0 = 1/M_ii that runtime changes are checked against "
        "(0: the start b0) [rad/s^2 per N m]",
        0.0,
        1e6,
    ),
)


def resolve_controller_parameters(values: Mapping[str, Any]) -> dict[str, Any]:
    """Defaults overridden by ``values``; unknown names, bad choices, out-of-range refused."""
    return resolve(CONTROLLER_PARAMETERS, values, error=ConfigError, what="controller parameter")


def build_controller(values: Mapping[str, Any]) -> Ladrc | Pid:
    """The joint controller described by ``values`` (names of ``CONTROLLER_PARAMETERS``).

    Raises
    ------
    ConfigError
        Unknown or out-of-range parameter, b0 not resolved (0), or an invalid combination
        (the controller's own dataclass validation), naming the parameter.
    """
    v = resolve_controller_parameters(values)
    b0 = v["b0"]
    if b0 <= 0.0 and (v["controller_type"] == "ladrc" or v["pid_tuning"] == "matched"):
        raise ConfigError(
            "parameter 'b0' must be > 0 [rad/s^2 per N m]: give it, or let the "
            "bring-up compute it from the nominal model (b0: 0.0 in the YAML)"
        )
    if v["controller_type"] == "ladrc":
        return Ladrc(
            LadrcParams(
                controller_bandwidth_rad_s=v["controller_bandwidth_rad_s"],
                observer_bandwidth_rad_s=v["observer_bandwidth_rad_s"],
                b0=b0,
                sample_time_s=v["control_period_s"],
                gains=v["gains"],
                acceleration_feedforward=v["acceleration_feedforward"],
                torque_limit_nm=v["torque_limit_nm"],
                rate_limit_nm_s=v["rate_limit_nm_s"],
                z3_limit_factor=v["z3_limit_factor"],
            )
        )
    common = dict(
        torque_limit_nm=v["torque_limit_nm"],
        rate_limit_nm_s=v["rate_limit_nm_s"],
        acceleration_feedforward=v["pid_acceleration_feedforward"],
        velocity_feedforward=v["pid_velocity_feedforward"],
    )
    if v["pid_tuning"] == "matched":
        params = PidParams.matched(
            v["controller_bandwidth_rad_s"],
            b0,
            derivative_filter_time_s=v["pid_derivative_filter_time_s"] or None,
            **common,
        )
    else:
        if b0 <= 0.0 and v["pid_acceleration_feedforward"]:
            raise ConfigError(
                "parameter 'pid_acceleration_feedforward' needs b0 > 0 (J_n = 1/b0) "
                "with manual PID gains"
            )
        params = PidParams(
            kp_nm_rad=v["pid_kp_nm_rad"],
            ki_nm_rad_s=v["pid_ki_nm_rad_s"],
            kd_nm_s_rad=v["pid_kd_nm_s_rad"],
            derivative_filter_time_s=v["pid_derivative_filter_time_s"],
            nominal_inertia_kg_m2=(1.0 / b0 if b0 > 0 else 0.0),
            **common,
        )
    return Pid(params)


def checked_change(values: Mapping[str, Any], plant_gain: float | None) -> LadrcParams | PidParams:
    """The core parameters a running controller may switch to (``Ladrc.retune``/``Pid.retune``).

    ``values`` are the controller's parameters after the change (names of
    ``CONTROLLER_PARAMETERS``). Checked as at start (ranges, choices, b0, the dataclasses'
    combinations), then the sampled loop on the nominal plant k0/s^2, k0 = ``plant_gain``
    (delta_ladrc.tuning.nominal_loop_radius), must be stable; ``plant_gain`` None skips that
    (no nominal plant known).

    Raises
    ------
    ConfigError
        With a one-line reason (what ``ros2 param set`` prints when the change is refused).
    """
    params = build_controller(values).params
    if plant_gain is not None and plant_gain > 0.0:
        h = float(values["control_period_s"])
        radius = nominal_loop_radius(params, plant_gain, h)
        if not radius < 1.0:
            if isinstance(params, LadrcParams):
                gains = (
                    f"w_c = {params.controller_bandwidth_rad_s:g} rad/s, w_o = "
                    f"{params.observer_bandwidth_rad_s:g} rad/s, b0 = {params.b0:.6g}, "
                    f"{params.gains} gains"
                )
            else:
                gains = (
                    f"kp = {params.kp_nm_rad:.6g}, ki = {params.ki_nm_rad_s:.6g}, kd = "
                    f"{params.kd_nm_s_rad:.6g}, Tf = {params.derivative_filter_time_s:.6g} s"
                )
            raise ConfigError(
                f"predicted unstable: with {gains} the sampled loop on the nominal plant "
                f"k0/s^2 (k0 = {plant_gain:.6g} rad/s^2 per N m, h = {h:g} s) has spectral "
                f"radius {radius:.4f} >= 1 (delta_ladrc.tuning)"
            )
    return params
