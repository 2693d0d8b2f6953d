"""Hostile configuration files: every loader loads them or refuses them in one line.

Property (hypothesis): for any mutation of a shipped configuration file, or of the parameter
mappings the bring-up writes as ros__parameters files, a loader either returns a valid object
or raises its package's configuration error (a ValueError of one of the documented families),
whose message is one line; never another exception (TypeError, KeyError, RecursionError,
OverflowError, a YAML error, ...), never a hang. The command lines turn that refusal into one
line on stderr and exit code 2.

Mutations: of the parsed document (a value replaced by a wrong type, NaN, inf, a huge or
negative number, None, a nested or deeply nested structure; a key deleted, renamed or added;
the top level replaced), and of the raw bytes (empty file, binary garbage, truncation, byte
changes, special YAML characters, hostile scalars spliced in as text, YAML bombs: aliases that
would expand to 9^9 elements, recursive anchors, deep nesting, a 5000-digit integer, non-UTF-8).

Runs are reproducible (derandomize, no example database). Each example has a soft time limit
(SIGALRM) and a hard one (faulthandler ends the process): a hang fails the test.
``--hypothesis-show-statistics`` shows the examples run per loader and how many were loaded
or refused, by family. The last test pins the inputs that broke a loader before its fix.
"""

from __future__ import annotations

import contextlib
import copy
import faulthandler
import io
import math
import re
import signal
import sys
import time
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, currently_in_test_context, event, given, settings
from hypothesis import strategies as st

from delta_bringup import bringup, simulate
from delta_bringup.compose import (
    PLANT,
    TRAJECTORY,
    controller_fqn,
    controller_parameters,
    node_parameters,
)
from delta_bringup.errors import BringupError
from delta_bringup.graph import GraphRun, plan_graph
from delta_bringup.scenario import Scenario, config_dir, load_scenario
from delta_ladrc.errors import DeltaLadrcError
from delta_ladrc.factory import build_controller
from delta_ros.param_spec import ParameterError
from delta_sim.errors import DeltaSimError
from delta_sim.params import RobotParams, load_robot_params
from delta_sim.plant_setup import JOINTS, build_plant
from delta_trajectory.config import TrajectorySpec, load_trajectory
from delta_trajectory.errors import TrajectoryError
from delta_trajectory.reference_setup import build_reference

pytestmark = [
    pytest.mark.slow,
    # A mutated but accepted w_o h > 0.5 warns; that is the controller's business, not ours.
    pytest.mark.filterwarnings("ignore::delta_ladrc.errors.ObserverTooFastWarning"),
]

CONFIG = config_dir()
ROBOT_YAML = CONFIG / "robot.yaml"
CONTROLLERS_YAML = CONFIG / "controllers.yaml"
TRAJECTORIES_YAML = CONFIG / "trajectories.yaml"
SCENARIO_YAMLS = sorted((CONFIG / "scenarios").glob("*.yaml"))

#: The configuration-error families of the packages (CONTRACTS.md); each is also a ValueError.
REFUSALS: tuple[type[Exception], ...] = (
    DeltaSimError,
    DeltaLadrcError,
    TrajectoryError,
    BringupError,
    ParameterError,
)
MAX_MESSAGE_CHARS = 1000  # a hostile value must not make the one line unreadable

EXAMPLES = 2000
SOFT_LIMIT_S = 5.0  # one example: a loader reads a few kB
HARD_LIMIT_S = 60.0  # a hang in C code that SIGALRM cannot interrupt

FUZZ = settings(
    max_examples=EXAMPLES,
    derandomize=True,
    database=None,
    deadline=None,  # timing on a shared 2-core machine varies; the limits below catch hangs
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    print_blob=False,
)


# --- what counts as a refusal ---------------------------------------------------------------
class ExampleTimeout(Exception):
    """One example ran longer than SOFT_LIMIT_S."""


@contextlib.contextmanager
def time_limit() -> Iterator[None]:
    def expire(signum: int, frame: Any) -> None:
        raise ExampleTimeout(f"example ran longer than {SOFT_LIMIT_S} s (a hang?)")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, SOFT_LIMIT_S)
    faulthandler.dump_traceback_later(HARD_LIMIT_S, exit=True, file=sys.__stderr__)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)
        faulthandler.cancel_dump_traceback_later()


def check_refusal(error: BaseException) -> str:
    """The message of a documented refusal: a package ValueError, one non-empty bounded line."""
    assert isinstance(error, REFUSALS) and isinstance(error, ValueError), repr(error)
    message = str(error)
    assert message.strip(), f"empty message from {type(error).__name__}"
    assert len(message.splitlines()) == 1, f"more than one line: {message!r}"
    assert len(message) <= MAX_MESSAGE_CHARS, f"{len(message)} characters: {message[:200]!r}..."
    # words, not a bare value (which key or file: see test_known_hostile_inputs_...)
    assert re.search(r"[A-Za-z_][A-Za-z0-9_]*", message), message
    return message


def outcome(load: Callable[..., Any], *args: Any) -> Any:
    """``load(*args)``: its result, or the refusal it raised (checked). Anything else escapes.

    The statistics (--hypothesis-show-statistics) count loads and refusals by family.
    """
    with time_limit():
        try:
            result = load(*args)
        except REFUSALS as error:
            check_refusal(error)
            if currently_in_test_context():
                event(f"refused: {type(error).__module__}.{type(error).__name__}")
            return error
    if currently_in_test_context():
        event("loaded")
    return result


# --- mutations of a parsed document ---------------------------------------------------------
NAN, INF = math.nan, math.inf
SPECIAL_NUMBERS = [0, -1, 1, 2**31, 2**63, 10**30, -(10**30), 10**400, -(10**400)]
SPECIAL_FLOATS = [NAN, INF, -INF, 1e308, -1e308, 5e-324, -0.0, 1e-300, 1e30]
SPECIAL_TEXTS = [
    "",
    " ",
    "nan",
    ".nan",
    "inf",
    "1e400",
    "0x10",
    "yes",
    "~",
    "a\nb",
    "\x00",
    "discrete",
    "ladrc",
    "pid",
    "none",
    "triangle",
    "step",
    "figure8",
    "circle",
    "robot.yaml",
    "/",
    "/dev/zero",
    "/dev/urandom",
    "../../../etc/passwd",
    "é" * 3,
]

scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(),
    st.integers(0, len(SPECIAL_NUMBERS) - 1).map(SPECIAL_NUMBERS.__getitem__),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from(SPECIAL_FLOATS),
    st.text(max_size=12),
    st.sampled_from(SPECIAL_TEXTS),
    st.binary(max_size=12),
    st.dates(),
)
keys = st.one_of(
    st.text(max_size=12),
    # keys a loader knows, among them optional ones the shipped files leave out
    st.sampled_from(
        [
            *("type", "kind", "ros__parameters", "b0", "robot", "scenario", "name", "seed"),
            *("robot_config", "controllers_config", "trajectories_config", "step_timeout_s"),
            *("description", "amplitude_nm", "frequency_hz", "phase_rad", "start_s"),
        ]
    ),
    st.integers(-3, 3),
    st.none(),
    st.booleans(),
    st.floats(allow_nan=False),
)
structures = st.recursive(
    scalars,
    lambda children: st.lists(children, max_size=4) | st.dictionaries(keys, children, max_size=4),
    max_leaves=8,
)


def near_misses(original: Any) -> list[Any]:
    """Values close to ``original`` that a user might write by mistake."""
    if isinstance(original, bool):
        return [not original, int(original), str(original).lower(), None]
    if isinstance(original, (int, float)):
        x = float(original) if abs(original) < 1e300 else 1e300
        return [-x, 0, x * 0.5, x * 2 + 1, x * 1e6, x * 1e300, -1e-12, str(original), [original]]
    if isinstance(original, str):
        return [original + "x", original.upper(), "", [original], {original: original}]
    if isinstance(original, list):
        return [
            original[:-1],
            original + original,
            [],
            [NAN] * len(original),
            [str(v) for v in original],
            [[v] for v in original],
            original[0] if original else None,
        ]
    if isinstance(original, dict):
        return [{}, list(original), list(original.values()), None]
    return [None]


def hostile_value(draw: st.DrawFn, original: Any) -> Any:
    choice = draw(st.integers(0, 9))
    if choice < 3:
        return draw(st.sampled_from(near_misses(original)))
    if choice < 7:
        return draw(scalars)
    if choice < 9:
        return draw(structures)
    return nested(draw, original)


def nested(draw: st.DrawFn, value: Any) -> Any:
    """``value`` under 1-300 levels of lists or mappings."""
    for _ in range(draw(st.sampled_from([1, 2, 5, 50, 300]))):
        value = [value] if draw(st.booleans()) else {"a": value}
    return value


def paths(node: Any, prefix: tuple = ()) -> Iterator[tuple]:
    """Every position in a document: () is the root, then keys and indices."""
    yield prefix
    if isinstance(node, dict):
        for key, child in node.items():
            yield from paths(child, (*prefix, key))
    elif isinstance(node, list):
        for index, child in enumerate(node):
            yield from paths(child, (*prefix, index))


def at(doc: Any, path: tuple) -> Any:
    for step in path:
        doc = doc[step]
    return doc


@st.composite
def mutated_documents(draw: st.DrawFn, document: Any) -> Any:
    doc = copy.deepcopy(document)
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(list(paths(doc))))
        op = draw(st.sampled_from(["replace", "replace", "replace", "delete", "add", "rename"]))
        if not path:
            if op == "add" and isinstance(doc, dict):
                doc[draw(keys)] = draw(structures)
            else:
                doc = hostile_value(draw, doc)
            continue
        parent, key = at(doc, path[:-1]), path[-1]
        if op == "replace":
            parent[key] = hostile_value(draw, parent[key])
        elif op == "delete":
            del parent[key]
        elif op == "add" and isinstance(at(doc, path), dict):
            at(doc, path)[draw(keys)] = draw(structures)
        elif op == "add" and isinstance(parent, list):
            parent.insert(key, draw(structures))
        elif op == "rename" and isinstance(parent, dict):
            parent[draw(keys | st.just(f"{key}x") | st.just(str(key).upper()))] = parent.pop(key)
        else:
            parent[key] = nested(draw, parent[key])
    return doc


_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


def dump(document: Any) -> bytes:
    """YAML of a mutated document; shared sub-structures come out as anchors and aliases."""
    return yaml.dump(document, Dumper=_DUMPER, sort_keys=False, allow_unicode=True).encode()


# --- mutations of the raw file --------------------------------------------------------------
LAUGHS = (
    "["
    + ", ".join(
        [
            "&l0 [lol, lol, lol, lol, lol, lol, lol, lol, lol]",
            *(f"&l{i} [" + ", ".join([f"*l{i - 1}"] * 9) + "]" for i in range(1, 9)),
        ]
    )
    + "]"
)  # 9^9 = 387,420,489 'lol' if anything expanded it
HOSTILE_SCALAR_TEXT = [
    ".nan",
    ".inf",
    "-.inf",
    "1e999",
    "1.0e999",
    "-1.0e999",
    "9" * 400,
    "9" * 5000,  # beyond Python's int-from-text limit (4300 digits)
    "0x" + "f" * 100,
    "0o17",
    "0b101",
    "1_000",
    "190:20:30",
    "~",
    "",
    "[",
    "{",
    "]",
    "[]",
    "{}",
    "*undefined",
    "&r [*r]",  # a list that contains itself
    "&r {a: *r}",
    LAUGHS,
    "[" * 200 + "]" * 200,
    "[" * 5000 + "]" * 5000,
    "{a: " * 300 + "1" + "}" * 300,
    "!!binary AAAA",
    "!!binary ~~~~",
    "!!python/object/apply:os.system [echo hi]",
    "!!set {a, b}",
    "!!timestamp 2001-12-14",
    "!!float abc",
    "!!int 1.5",
    "!!str 1.0",
    "!!omap [a: 1, b: 2]",
    "2001-12-14",
    "2001-12-14T21:59:43.10-05:00",
    "yes",
    "off",
    "'1.0'",
    '"\\x00"',
    '"\\ud800"',
    "|\n  two\n  lines",
    "- a\n- b",
    "? [1, 2]\n: 3",
    "[1, 2]: 3",
    "@",
    "`",
    "%YAML 1.1",
    "/dev/zero",
]
TOP_LEVELS = [
    b"",
    b" \n\t\n",
    b"# only a comment\n",
    b"---\n...\n",
    b"~\n",
    b"42\n",
    b"'text'\n",
    b"- a\n- b\n",
    b"[robot, scenario, trajectories]\n",
    b"!!set {robot, scenario}\n",
    b"--- {}\n--- {}\n",  # two documents
    b"\xef\xbb\xbf",  # a BOM alone
    b"\x00\x01\x02",
    b"\xff\xfe\x00",
]
SPECIAL_CHARACTERS = [
    "{",
    "}",
    "[",
    "]",
    ":",
    "- ",
    "&",
    "*",
    "!",
    "%",
    "'",
    '"',
    "\t",
    "\x00",
    "\n  ",
    "\n",
    "#",
    ",",
    "?",
    "|",
    ">",
]
_VALUE_RE = re.compile(r"^(\s*(?:- )?[^#\s][^:#]*:)[ \t]+(.+?)[ \t]*(#.*)?$", re.MULTILINE)


@st.composite
def mutated_bytes(draw: st.DrawFn, text: str) -> bytes:
    data = text.encode()
    kind = draw(
        st.sampled_from(
            ["top", "binary", "truncate", "bytes", "insert", "splice", "splice", "splice", "bomb"]
        )
    )
    if kind == "top":
        return draw(st.sampled_from(TOP_LEVELS))
    if kind == "binary":
        return draw(st.binary(min_size=1, max_size=400))
    if kind == "truncate":
        return data[: draw(st.integers(0, len(data)))]
    if kind == "bytes":
        out = bytearray(data)
        for _ in range(draw(st.integers(1, 8))):
            out[draw(st.integers(0, len(out) - 1))] = draw(st.integers(0, 255))
        return bytes(out)
    if kind == "insert":
        at_ = draw(st.integers(0, len(text)))
        return (text[:at_] + draw(st.sampled_from(SPECIAL_CHARACTERS)) + text[at_:]).encode()
    values = list(_VALUE_RE.finditer(text))
    match = draw(st.sampled_from(values))
    if kind == "bomb":
        hostile = draw(st.sampled_from([LAUGHS, "&r [*r]", "[" * 5000 + "]" * 5000]))
    else:
        hostile = draw(st.sampled_from(HOSTILE_SCALAR_TEXT))
    out = text[: match.start(2)] + hostile + text[match.end(2) :]
    encoding = draw(st.sampled_from(["utf-8"] * 6 + ["utf-16", "latin-1"]))
    return out.encode(encoding, errors="replace")


def hostile_files(path: Path, document_key: Callable[[Any], Any] = lambda d: d) -> Any:
    """Bytes of a mutated copy of ``path``: mutated as a document (2/3) or as bytes (1/3)."""
    text = path.read_text(encoding="utf-8")
    document = yaml.safe_load(text)
    return st.one_of(
        mutated_documents(document).map(dump),
        mutated_documents(document).map(dump),
        mutated_bytes(text),
    )


@pytest.fixture(scope="module")
def workdir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("hostile")


def written(workdir: Path, data: bytes, name: str = "config.yaml") -> Path:
    path = workdir / name
    path.write_bytes(data)
    return path


# --- the loaders ----------------------------------------------------------------------------
@FUZZ
@given(data=hostile_files(ROBOT_YAML))
def test_robot_loader_refuses_hostile_files_in_one_line(workdir: Path, data: bytes) -> None:
    result = outcome(load_robot_params, written(workdir, data))
    if isinstance(result, RobotParams):
        assert all(math.isfinite(v) for v in result.to_dict().values())


@pytest.fixture(scope="module")
def nominal_b0() -> np.ndarray:
    parameters = node_parameters(load_scenario(CONFIG / "scenarios" / "figure8.yaml"))
    return np.array([parameters[controller_fqn(j)]["b0"] for j in JOINTS])


@FUZZ
@given(data=hostile_files(CONTROLLERS_YAML), controller=st.sampled_from(["ladrc", "pid"]))
def test_controllers_loader_refuses_hostile_files_in_one_line(
    workdir: Path, nominal_b0: np.ndarray, data: bytes, controller: str
) -> None:
    def load(path: Path) -> list:
        blocks = controller_parameters(path, controller, 0.001, nominal_b0, 1.0)
        return [build_controller(values) for values in blocks.values()]

    result = outcome(load, written(workdir, data))
    if isinstance(result, list):
        assert len(result) == 3


TRAJECTORY_NAMES = list(yaml.safe_load(TRAJECTORIES_YAML.read_text())["trajectories"])


@FUZZ
@given(data=hostile_files(TRAJECTORIES_YAML), name=st.sampled_from(TRAJECTORY_NAMES))
def test_trajectory_loader_refuses_hostile_files_in_one_line(
    workdir: Path, data: bytes, name: str
) -> None:
    def load(path: Path) -> TrajectorySpec:
        spec = load_trajectory(name, path)
        # what the trajectory node does with it next: the joint reference from the start pose
        setup = build_reference({"trajectories_config": str(path), "trajectory": name}, False)
        q, qd, qdd = setup.reference.sample(0.0)
        assert np.all(np.isfinite(np.concatenate([q, qd, qdd])))
        return spec

    outcome(load, written(workdir, data))


SCENARIO_FILES = st.one_of([hostile_files(path) for path in SCENARIO_YAMLS])


@FUZZ
@given(data=SCENARIO_FILES)
def test_scenario_loader_refuses_hostile_files_in_one_line(workdir: Path, data: bytes) -> None:
    def load(path: Path) -> Scenario:
        scenario = load_scenario(path)
        # a loaded scenario composes, or is refused by the composition, in one line too
        dry_compose(scenario)
        return scenario

    outcome(load, written(workdir, data, "scenario.yaml"))


def dry_compose(scenario: Scenario, controller: str | None = None) -> dict:
    """What simulate and the bring-up do before anything runs: compose the node parameters and
    build the plant, the reference and the controllers from them (no feasibility check, whose
    cost grows with the duration; tests/unit/test_trajectory_feasibility.py covers it)."""
    parameters = node_parameters(scenario, controller, check_feasibility=False)
    build_plant(parameters[PLANT])
    build_reference(parameters[TRAJECTORY], check=False)
    for joint in JOINTS:
        build_controller(parameters[controller_fqn(joint)])
    return parameters


# --- the parameter files the bring-up writes (ros__parameters), read through the tables -----
@pytest.fixture(scope="module")
def shipped_parameters() -> dict[str, dict[str, Any]]:
    return node_parameters(load_scenario(CONFIG / "scenarios" / "figure8_triangle.yaml"))


BUILDERS: dict[str, Callable[[dict], Any]] = {
    PLANT: build_plant,
    TRAJECTORY: lambda values: build_reference(values, check=False),
    controller_fqn("joint1"): build_controller,
}


@FUZZ
@given(node=st.sampled_from(sorted(BUILDERS)), data=st.data())
def test_parameter_tables_refuse_hostile_values_in_one_line(
    shipped_parameters: dict[str, dict[str, Any]], node: str, data: st.DataObject
) -> None:
    values = data.draw(mutated_documents(shipped_parameters[node]))
    if not isinstance(values, dict):
        values = {"value": values}
    outcome(BUILDERS[node], values)


# --- the command lines ----------------------------------------------------------------------
CLI_SETTINGS = settings(
    FUZZ,
    max_examples=150,
    suppress_health_check=[*FUZZ.suppress_health_check, HealthCheck.function_scoped_fixture],
)


@pytest.fixture
def dry_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    """simulate and bringup stop after their refusal path: nothing runs, no node starts."""

    class Composed:
        def format_table(self) -> str:
            return "composed"

    def compare(scenario: Scenario, controllers: Any, settle_s: Any) -> Composed:
        for controller in controllers:
            dry_compose(scenario, controller)
        return Composed()

    def run_graph(
        scenario: Scenario,
        controller: Any,
        run_dir: Path,
        record: Any,
        options: Any = None,
        live: bool = False,
    ) -> GraphRun:
        with monkeypatch.context() as m:
            m.setattr(
                "delta_bringup.plan.node_parameters",
                lambda s, c: node_parameters(s, c, check_feasibility=False),
            )
            plan = plan_graph(scenario, controller, run_dir, record, options=options)
        return GraphRun(returncode=0, run_dir=plan.run_dir, bag_dir=plan.bag_dir)

    monkeypatch.setattr(simulate, "compare", compare)
    monkeypatch.setattr(bringup, "run_graph", run_graph)
    # a dry run records no bag: nothing for the bring-up's results table to analyse
    monkeypatch.setattr(bringup, "results_table", lambda bag_dir, out: "")


def run_cli(main: Callable[[list[str]], int], argv: list[str]) -> tuple[int, str]:
    stderr = io.StringIO()
    with (
        contextlib.redirect_stderr(stderr),
        contextlib.redirect_stdout(io.StringIO()),
        time_limit(),
    ):
        code = main(argv)
    return code, stderr.getvalue()


@CLI_SETTINGS
@given(data=SCENARIO_FILES)
@pytest.mark.usefixtures("dry_runs")
def test_command_lines_refuse_a_hostile_scenario_with_one_line_and_exit_2(
    workdir: Path, data: bytes
) -> None:
    path = written(workdir, data, "cli.yaml")
    for name, main, extra in (
        ("simulate", simulate.main, []),
        ("bringup", bringup.main, ["--run-dir", str(workdir / "run")]),
    ):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            code, stderr = run_cli(main, ["--scenario", str(path), *extra])
        event(f"{name}: exit {code}")
        if code == 0:
            assert stderr == "", stderr
            continue
        assert code == 2, (name, code, stderr)
        assert stderr.count("\n") == 1 and stderr.endswith("\n"), stderr
        assert stderr.startswith(f"[{name}] refused: "), stderr
        assert len(stderr) <= MAX_MESSAGE_CHARS + 40


# --- the inputs that broke a loader before it was fixed -------------------------------------
def _load_controllers(path: Path) -> list:
    b0 = np.full(3, 0.5)
    return [
        build_controller(v) for v in controller_parameters(path, "ladrc", 1e-3, b0, 1.0).values()
    ]


def _load_scenario(path: Path) -> Scenario:
    scenario = load_scenario(path)
    dry_compose(scenario)
    return scenario


LOADERS: dict[str, Callable[[Path], Any]] = {
    "robot.yaml": load_robot_params,
    "controllers.yaml": _load_controllers,
    "trajectories.yaml": lambda path: load_trajectory("circle", path),
    "scenarios/figure8.yaml": _load_scenario,
}
B0 = "    b0: 0.0 "


@pytest.mark.parametrize(
    ("file", "old", "new", "words", "before"),
    [
        ("robot.yaml", "0.330", "9" * 400, "'base_radius_m' = 999", "OverflowError"),
        ("robot.yaml", "0.330", "9" * 5000, "YAML cannot hold: Exceeds the limit", "ValueError"),
        ("robot.yaml", "0.330", LAUGHS, "'base_radius_m' must be", "hang in repr"),
        ("robot.yaml", "0.330", "[" * 990 + "]" * 990, "'base_radius_m'", "RecursionError"),
        ("robot.yaml", "0.330", "[", "not valid YAML: while parsing", "multi-line message"),
        ("robot.yaml", "# Delta", "\udcff# Delta", "not UTF-8 text (byte 0)", "UnicodeDecodeError"),
        ("trajectories.yaml", "0.15 ", "10" * 200 + " ", "circle.radius_m = 1010", "OverflowError"),
        ("trajectories.yaml", "kind: circle", "kind: [circle]", "circle.kind = [", "TypeError"),
        (
            "controllers.yaml",
            B0,
            "    b0: fast ",
            "joint1/controller: parameter 'b0' must",
            "ValueError",
        ),
        ("controllers.yaml", B0, "    b0: -1.0 ", "'b0' = -1.0 out of range", "nominal b0 used"),
        (
            "controllers.yaml",
            "  ros__parameters:",
            "  ros__parameters: 1",
            "not valid YAML",
            "a yaml error",
        ),
        (
            "controllers.yaml",
            "/joint1/controller:\n",
            "/joint1/controller: [1]\n/joint1/other:\n",
            "'/joint1/controller' must be a mapping",
            "AttributeError",
        ),
        ("scenarios/figure8.yaml", "5.0 ", "[5.0] ", "scenario.duration_s", "TypeError"),
        (
            "scenarios/figure8.yaml",
            "seed: 1}",
            "seed: 1.5}",
            "sensor.seed must be",
            "ran with seed 1",
        ),
        ("scenarios/figure8.yaml", "seed: 1}", "seed: x}", "sensor.seed must be", "ValueError"),
        (
            "scenarios/figure8.yaml",
            "{type: none}",
            "{type: none, start_s: x}",
            "start_s",
            "ValueError",
        ),
        (
            "scenarios/figure8.yaml",
            "{type: none}",
            "7",
            "disturbance must be a mapping",
            "TypeError",
        ),
        (
            "scenarios/figure8.yaml",
            "name: figure8",
            "name: ../x/y",
            "scenario.name must be",
            "a path",
        ),
        (
            "scenarios/figure8.yaml",
            "output_dir: runs",
            "output_dir: runs\n  robot_config: /dev/zero",
            "larger than 1000000 bytes",
            "read forever",
        ),
    ],
)
def test_known_hostile_inputs_are_refused_naming_the_problem(
    workdir: Path, file: str, old: str, new: str, words: str, before: str
) -> None:
    """Each of these ended in ``before`` (an exception other than a refusal, a hang, a message
    over several lines, a value silently changed) until its loader was fixed."""
    text = (CONFIG / file).read_text(encoding="utf-8")
    assert old in text
    data = text.replace(old, new, 1).encode("utf-8", errors="surrogateescape")
    started = time.monotonic()
    error = outcome(LOADERS[file], written(workdir, data, Path(file).name))
    assert isinstance(error, REFUSALS), f"loaded: {error!r}"
    assert words in str(error), str(error)
    assert time.monotonic() - started < 2.0
