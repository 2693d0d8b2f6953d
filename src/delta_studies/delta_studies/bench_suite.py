"""The evaluation bench ``delta-bench-1``: which tests a controller runs, and how each is judged.

A named, versioned suite (:data:`SUITE_ID`) of short graph runs, each a scenario built from one
of config/scenarios/ with its changes (:class:`BenchTest`):

- the paper's three trajectories (circle, 8-shaped space helix ``figure8``, Adept cycle), each
  nominal and with the paper's triangular-wave torque disturbance (15 N m, 1.5 Hz, phases
  120 deg apart: config/scenarios/figure8_triangle.yaml);
- model error: the figure-8 with a true payload of 0 kg and 5 kg while the controllers are
  given the nominal 2 kg model (``b0`` of the parameter file);
- measurement noise at two levels on the disturbed figure-8: the frontier study's sensor (20 urad
  std, a 20-bit encoder's quantization, seed 7) and 100 urad;
- a torque step on a held pose (rejection and recovery), and the held pose with and without
  the low noise (the noise-torque measurement of the error vs noise-torque frontier,
  ``delta_studies.frontier``);
- with ``realtime``: the disturbed figure-8 and circle at 1 kHz on the wall clock.

Pass or fail (:func:`grade`), per test, from limits of the robot and of the task only, never
from any controller's numbers:

- ``completed``: the run ended ``completed`` (no verdict: crash, stale command, wrong stamp,
  step timeout, intruder, non-finite commands, ...) and its bag holds every command;
- ``bounded``: no divergence (``delta_studies.cases.divergence_verdict``: finite state, no
  locked saturation, no growing error, last-second joint RMS error under 50 mrad);
- ``tracking``: Cartesian RMS and maximum error over the window within the test's bound, a
  tolerance of its task (:data:`BOUNDS`): following a path (circle, figure-8 and their
  variants), RMS <= 0.5 % and max <= 1 % of the path's largest extent (circle 300 mm,
  figure-8 400 mm); the Adept pick-and-place cycle, max <= 20 % and RMS <= 10 % of its 25 mm
  lift (the part clears the conveyor); holding a pose (held-pose and step tests), max <= 2 mm
  and RMS <= 1 mm (a gripper's capture tolerance). The error is that of the measured angles, as
  the bag holds them (the same as the true ones without sensor noise);
- ``torque``: the commanded peak within the drive's limit (``torque_limit_nm`` of
  config/robot.yaml) and at most :data:`SATURATION_BUDGET_S` in total at it;
- ``recovery`` (the step test): back within :data:`RECOVERY_BAND_MRAD` of the pre-step error on
  every joint within :data:`RECOVERY_LIMIT_S` of the step, and staying there.

A test passes when every check passes; the suite passes when every test does.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from delta_bringup.scenario import ModelError, Scenario, config_dir, load_scenario
from delta_sim.closed_loop import SensorModel
from delta_sim.params import load_robot_params

SUITE_ID = "delta-bench-1"
"""Name and version of the suite: every output carries it, the baseline cache is keyed by it.
A change of any test, limit or rule below gets a new number."""

BOUNDS = {
    # task: (RMS [mm], max [mm], reason); module docstring
    "circle": (1.5, 3.0, "path following: 0.5 % / 1 % of the circle's 300 mm"),
    "figure8": (2.0, 4.0, "path following: 0.5 % / 1 % of the figure-8's 400 mm"),
    "adept": (2.5, 5.0, "pick and place: 10 % / 20 % of the Adept cycle's 25 mm lift"),
    "hold": (1.0, 2.0, "holding a pose: a gripper's 2 mm capture tolerance"),
}
"""Tracking bound per task: Cartesian RMS and maximum error over the metrics window [mm]."""
SATURATION_BUDGET_S = 0.1
"""Most time a run may command the torque limit, in total over the window [s]."""
RECOVERY_BAND_MRAD = 0.5
"""The step test: the band around the pre-step joint error that counts as recovered [mrad]
(about 0.2 mm at the platform through the 0.42 m upper arm)."""
RECOVERY_LIMIT_S = 0.5
"""The step test: longest time from the step to recovery [s]."""
PRE_STEP_WINDOW_S = 0.2
"""The step test: the pre-step error is the mean over this long before the step [s]."""
STEP_AMPLITUDE_NM = 30.0
"""The step test's torque on every joint [N m] (a tenth of the 300 N m limit)."""
STEP_START_S = 1.0
"""The step test's step time [s]."""
HOLD_WINDOW_S = 1.0
"""Metrics window start of the held-pose tests [s] (the frontier's, after the start-up)."""
NOISE_LOW_RAD = 20e-6
NOISE_HIGH_RAD = 100e-6
QUANTIZATION_RAD = 2.0 * math.pi / 2**20  # a 20-bit encoder on the arm
SENSOR_SEED = 7  # the frontier study's seed
TRIANGLE_SOURCE = "figure8_triangle"  # the paper's triangular wave: this scenario's disturbance

KINDS = ("tracking", "disturbed", "model", "noise", "step", "hold", "realtime")


@dataclass(frozen=True)
class BenchTest:
    """One test of the suite: a scenario of config/scenarios/ with the test's changes.

    ``pair``: the undisturbed test of a disturbed one (rejection ratio); ``window_s``: metrics
    window start [s] (None: the trajectory's entry time).
    """

    name: str
    kind: str
    description: str
    base: str  # scenario name of config/scenarios/
    duration_s: float  # simulated [s]
    trajectory: str | None = None  # None: the base scenario's
    disturbance: Mapping[str, Any] = field(default_factory=lambda: {"type": "none"})
    payload_scale: float = 1.0  # true payload = scale x nominal (the controllers get nominal)
    noise_std_rad: float = 0.0
    quantization_rad: float = 0.0
    sensor_seed: int = 1
    mode: str = "lockstep"
    window_s: float | None = None
    pair: str | None = None

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"test {self.name}: kind must be one of {KINDS}, got {self.kind!r}")
        object.__setattr__(self, "disturbance", dict(self.disturbance))

    @property
    def task(self) -> str:
        """The task whose tolerance bounds the test's error (a key of :data:`BOUNDS`)."""
        return "hold" if self.trajectory == "hold" else self.base

    @property
    def bound(self) -> tuple[float, float, str]:
        """(RMS [mm], max [mm], reason) of the test's tracking bound."""
        return BOUNDS[self.task]

    def scenario(self) -> Scenario:
        """The test's scenario (recorded; named after the test)."""
        base = load_scenario(self.base)
        return dataclasses.replace(
            base,
            name=self.name,
            trajectory=self.trajectory or base.trajectory,
            duration_s=self.duration_s,
            disturbance=dict(self.disturbance),
            model_error=ModelError(payload_scale=self.payload_scale),
            sensor=SensorModel(self.noise_std_rad, self.quantization_rad, self.sensor_seed),
            mode=self.mode,
            record=True,
        )

    def to_dict(self) -> dict[str, Any]:
        rms, peak, reason = self.bound
        return {
            **dataclasses.asdict(self),
            "tracking_rms_mm": rms,
            "tracking_max_mm": peak,
            "bound": reason,
        }


def triangle() -> dict[str, Any]:
    """The paper's triangular-wave disturbance (config/scenarios/figure8_triangle.yaml)."""
    return dict(load_scenario(TRIANGLE_SOURCE).disturbance)


def step() -> dict[str, Any]:
    """The step test's disturbance: :data:`STEP_AMPLITUDE_NM` on every joint from
    :data:`STEP_START_S` on."""
    return {"type": "step", "amplitude_nm": [STEP_AMPLITUDE_NM] * 3, "start_s": STEP_START_S}


def suite_tests(realtime: bool = False) -> list[BenchTest]:
    """Every test of the suite, in order (the realtime ones last, with ``realtime``)."""
    tri = triangle()
    low = dict(noise_std_rad=NOISE_LOW_RAD, quantization_rad=QUANTIZATION_RAD)
    tests = [
        BenchTest("circle", "tracking", "circle, nominal", "circle", 2.5),
        BenchTest(
            "circle_triangle", "disturbed", "circle, triangular disturbance", "circle", 2.5,
            disturbance=tri, pair="circle",
        ),
        BenchTest("figure8", "tracking", "figure-8 helix, nominal", "figure8", 3.0),
        BenchTest(
            "figure8_triangle", "disturbed", "figure-8 helix, triangular disturbance",
            "figure8", 3.0, disturbance=tri, pair="figure8",
        ),
        BenchTest("adept", "tracking", "Adept cycle, nominal", "adept", 2.4),
        BenchTest(
            "adept_triangle", "disturbed", "Adept cycle, triangular disturbance", "adept", 2.4,
            disturbance=tri, pair="adept",
        ),
        BenchTest(
            "payload_0kg", "model", "figure-8, true payload 0 kg (tuned for 2 kg)", "figure8",
            3.0, payload_scale=0.0,
        ),
        BenchTest(
            "payload_5kg", "model", "figure-8, true payload 5 kg (tuned for 2 kg)", "figure8",
            3.0, payload_scale=2.5,
        ),
        BenchTest(
            "noise_low", "noise", "disturbed figure-8, sensor 20 urad + 20-bit quantization",
            "figure8", 3.0, disturbance=tri, sensor_seed=SENSOR_SEED, **low,
        ),
        BenchTest(
            "noise_high", "noise", "disturbed figure-8, sensor 100 urad + 20-bit quantization",
            "figure8", 3.0, disturbance=tri, noise_std_rad=NOISE_HIGH_RAD,
            quantization_rad=QUANTIZATION_RAD, sensor_seed=SENSOR_SEED,
        ),
        BenchTest(
            "step", "step", f"held pose, {STEP_AMPLITUDE_NM:g} N m step at {STEP_START_S:g} s",
            "figure8", 2.5, trajectory="hold", disturbance=step(), window_s=HOLD_WINDOW_S,
        ),
        BenchTest(
            "hold", "hold", "held pose, perfect sensor (noise-torque twin)", "figure8", 2.5,
            trajectory="hold", window_s=HOLD_WINDOW_S, sensor_seed=SENSOR_SEED,
        ),
        BenchTest(
            "hold_noise", "hold", "held pose, sensor 20 urad + 20-bit quantization", "figure8",
            2.5, trajectory="hold", window_s=HOLD_WINDOW_S, sensor_seed=SENSOR_SEED, **low,
        ),
    ]  # fmt: skip
    if realtime:
        tests += [
            BenchTest(
                "figure8_triangle_rt", "realtime", "disturbed figure-8, realtime 1 kHz",
                "figure8", 3.0, disturbance=tri, mode="realtime",
            ),
            BenchTest(
                "circle_triangle_rt", "realtime", "disturbed circle, realtime 1 kHz", "circle",
                2.5, disturbance=tri, mode="realtime",
            ),
        ]  # fmt: skip
    return tests


def select(tests: Sequence[BenchTest], names: Sequence[str] | None) -> list[BenchTest]:
    """The tests named (in suite order), each paired test's partner added; all if None.

    Raises ValueError naming an unknown test.
    """
    if not names:
        return list(tests)
    by_name = {t.name: t for t in tests}
    unknown = [n for n in names if n not in by_name]
    if unknown:
        raise ValueError(f"unknown test(s) {unknown}; the suite has {list(by_name)}")
    wanted = set(names)
    wanted |= {by_name[n].pair for n in names if by_name[n].pair}
    return [t for t in tests if t.name in wanted]


@dataclass(frozen=True)
class Limits:
    """The limits every test is judged against (module docstring)."""

    torque_limit_nm: float
    torque_limit_source: str
    saturation_budget_s: float = SATURATION_BUDGET_S
    recovery_band_mrad: float = RECOVERY_BAND_MRAD
    recovery_limit_s: float = RECOVERY_LIMIT_S

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def robot_limits() -> Limits:
    """The suite's limits, with the torque limit of config/robot.yaml."""
    path = config_dir() / "robot.yaml"
    return Limits(float(load_robot_params(path).torque_limit_nm), str(path.name))


def definition(tests: Sequence[BenchTest], limits: Limits) -> dict[str, Any]:
    """The suite as JSON: id, tests, limits, rules (what the scorecard and the cache key hold)."""
    return {
        "id": SUITE_ID,
        "tests": [t.to_dict() for t in tests],
        "limits": limits.to_dict(),
        "rules": {
            "completed": "the run ended 'completed' with every command recorded",
            "bounded": "no divergence (finite, no locked saturation, no growing or large error)",
            "tracking": "Cartesian RMS and max over the window within the test's bound: "
            + "; ".join(f"{k} {r:g} / {m:g} mm ({why})" for k, (r, m, why) in BOUNDS.items()),
            "torque": f"commanded peak <= {limits.torque_limit_nm:g} N m "
            f"({limits.torque_limit_source}) and <= {limits.saturation_budget_s:g} s at it",
            "recovery": f"step test: within {limits.recovery_band_mrad:g} mrad of the pre-step "
            f"error within {limits.recovery_limit_s:g} s",
        },
        "pre_step_window_s": PRE_STEP_WINDOW_S,
    }


# --------------------------------------------------------------------------- the rules


def check(name: str, value: float, limit: float, unit: str, passed: bool | None = None) -> dict:
    """One check: ``value`` against ``limit`` (passed: value <= limit unless given)."""
    ok = (math.isfinite(value) and value <= limit) if passed is None else passed
    return {"check": name, "value": value, "limit": limit, "unit": unit, "passed": bool(ok)}


def grade(test: BenchTest, outcome: Mapping[str, Any], limits: Limits) -> dict[str, Any]:
    """Pass or fail of one run of ``test`` (module docstring gives the rules).

    Parameters
    ----------
    test : BenchTest
    outcome : Mapping
        ``verdict`` ('completed', or the verdict that ended the run: 'crash', 'stale_command',
        ...) and, for a completed run, ``metrics`` (``cartesian_rms_mm``, ``cartesian_max_mm``,
        ``torque_peak_nm``, ``saturation_time_s``, ``divergence``; the step test
        ``recovery_time_s``).
    limits : Limits

    Returns
    -------
    dict
        ``passed`` (bool), ``verdict`` (as given), ``failed`` (names of the failed checks, or
        the verdict when the run did not complete) and ``checks`` (one per rule: ``check``,
        ``value``, ``limit``, ``unit``, ``passed``).
    """
    verdict = str(outcome.get("verdict") or "failed")
    if verdict != "completed":
        checks = [check("completed", math.nan, math.nan, "", passed=False)]
        checks[0]["verdict"] = verdict
        return {"passed": False, "verdict": verdict, "failed": [verdict], "checks": checks}
    m = outcome.get("metrics") or {}

    def get(key: str) -> float:
        value = m.get(key)
        return float(value) if isinstance(value, (int, float)) else math.nan

    divergence = str(m.get("divergence", "missing"))
    checks = [
        check("completed", 0.0, 0.0, "", passed=True),
        {
            "check": "bounded",
            "value": divergence,
            "limit": "bounded",
            "unit": "",
            "passed": divergence == "bounded",
        },
        check("tracking_rms", get("cartesian_rms_mm"), test.bound[0], "mm"),
        check("tracking_max", get("cartesian_max_mm"), test.bound[1], "mm"),
        check("torque_peak", get("torque_peak_nm"), limits.torque_limit_nm * (1 + 1e-9), "N m"),
        check("saturation", get("saturation_time_s"), limits.saturation_budget_s, "s"),
    ]
    checks[4]["limit"] = limits.torque_limit_nm
    if test.kind == "step":
        checks.append(check("recovery", get("recovery_time_s"), limits.recovery_limit_s, "s"))
    failed = [c["check"] for c in checks if not c["passed"]]
    return {"passed": not failed, "verdict": verdict, "failed": failed, "checks": checks}


def suite_passed(grades: Mapping[str, Mapping[str, Any]]) -> bool:
    """Every test passed (an empty suite does not pass)."""
    return bool(grades) and all(g["passed"] for g in grades.values())
