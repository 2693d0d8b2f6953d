"""The layout: one package per job, dependency arrows pointing one way, declared dependencies.

- Imports between the project's packages follow ``ALLOWED`` (docs/model.md, "Layout"): nothing
  depends on a package above it. The controller cores (every delta_ladrc module but the node
  and the parameter table) and the bag cores import nothing of ours.
- Every package.xml declares what its code imports: the project's packages as <depend>, ROS
  packages and Python libraries by their key (or, without a rosdep key, in a comment).
- Between the modules of all packages: no import cycle (two modules importing each other, at any
  depth of either file, directly or through others), and no module imports a private name
  (``_name``) of another module; a private module (``delta_sim._fast``) is a package's own:
  imported as a module, and only by its own package (``from delta_sim import _fast`` in another
  package is refused as well; delta_sim.kernels is the public name of its kernels).
- No module changes ``sys.path``; setup.py files install nothing through ``../`` paths.
- Every ``ros2 run PACKAGE EXECUTABLE`` the README names is an executable of the installed
  workspace, found through the ament index as ``ros2 run`` finds it; the launch file is installed
  and declares each of its arguments with a description.
"""

from __future__ import annotations

import ast
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SRC = REPO / "src"
PACKAGES = sorted(p.name for p in SRC.iterdir() if (p / "package.xml").is_file())

ALLOWED = {
    "delta_protocol": set(),
    "delta_ros": {"delta_protocol"},
    "delta_sim": {"delta_protocol", "delta_ros"},
    "delta_ladrc": {"delta_protocol", "delta_ros"},
    "delta_trajectory": {"delta_protocol", "delta_sim", "delta_ros"},
    "delta_bag": {"delta_protocol", "delta_ros"},
    "delta_analysis": {"delta_protocol", "delta_sim", "delta_bag", "delta_ros"},
    # the description's data, the `urdf` command and the live view; the generator itself is in
    # delta_sim, which publishes the description and must not depend on this package
    "delta_description": {"delta_protocol", "delta_sim", "delta_bag", "delta_ros"},
    "delta_bringup": {
        "delta_sim",
        "delta_ladrc",
        "delta_trajectory",
        "delta_bag",
        "delta_analysis",
        "delta_description",
        "delta_ros",
        "delta_protocol",
    },
    "delta_studies": {
        "delta_bringup",
        "delta_sim",
        "delta_ladrc",
        "delta_trajectory",
        "delta_bag",
        "delta_analysis",
        "delta_ros",
        "delta_protocol",
    },
}
# Modules of a package that may import nothing of ours but their own package (a node's
# executables, PACKAGE/bin/*, call its ROS adapter: delta_ros.entry).
SELF_CONTAINED = {
    "delta_ladrc": lambda name: name not in {"delta_ladrc.controller_node", "delta_ladrc.factory"},
    "delta_bag": lambda name: not name.endswith("_node"),
    "delta_protocol": lambda name: True,
}
# Import name -> the package.xml key that declares it (None: standard library or build tool).
KEYS = {
    "numpy": "python3-numpy",
    "scipy": "python3-scipy",
    "yaml": "python3-yaml",
    "matplotlib": "python3-matplotlib",
    "mpl_toolkits": "python3-matplotlib",  # ships with matplotlib (its 3-D axes)
    "mcap": "mcap",
    "mcap_ros2": "mcap-ros2-support",
    "numba": "numba",
    "setuptools": None,
}


def modules(package: str) -> dict[str, Path]:
    """Dotted module name -> file, for every module of ``package`` (launch files included)."""
    root = SRC / package
    out = {}
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root)
        if rel.parts[0] in ("build", "test") or path.name == "setup.py":
            continue
        parts = list(rel.with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def imported_top_levels(path: Path) -> set[str]:
    """Top-level names of every module ``path`` imports, at any depth of the file."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


def declared(package: str) -> tuple[set[str], str]:
    """(dependency keys, comment text) of a package.xml."""
    text = (SRC / package / "package.xml").read_text()
    tree = ET.fromstring(text)
    keys = {e.text.strip() for e in tree if e.tag.endswith("depend") and e.text}
    comments = " ".join(re.findall(r"<!--(.*?)-->", text, flags=re.S))
    return keys, comments


def test_every_package_is_known() -> None:
    assert set(PACKAGES) == set(ALLOWED), "a package was added: give it its arrows in ALLOWED"


@pytest.mark.parametrize("package", PACKAGES)
def test_dependency_arrows_point_one_way(package: str) -> None:
    wrong = []
    for name, path in modules(package).items():
        ours = {m for m in imported_top_levels(path) if m in ALLOWED} - {package}
        allowed = ALLOWED[package]
        if package in SELF_CONTAINED and SELF_CONTAINED[package](name):
            allowed = set()
        if ours - allowed:
            wrong.append(f"{name} imports {sorted(ours - allowed)}")
    assert not wrong, "\n".join(wrong)


def all_modules() -> dict[str, Path]:
    """Dotted name -> file of every module of every package (launch files excluded)."""
    out = {}
    for package in PACKAGES:
        for name, path in modules(package).items():
            if path.parent.name != "launch":
                out[name] = path
    return out


def imported_modules(path: Path, known: dict[str, Path]) -> dict[str, set[str]]:
    """Our modules that ``path`` imports (at any depth of the file) -> the names it takes from
    each (``from M import a, b``: M -> {a, b}, or M.a -> set() where M.a is itself a module)."""
    out: dict[str, set[str]] = {}
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name in known:
                    out.setdefault(alias.name, set())
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module in known:
            for alias in node.names:
                sub = f"{node.module}.{alias.name}"
                if sub in known:
                    out.setdefault(sub, set())
                else:
                    out.setdefault(node.module, set()).add(alias.name)
    return out


def test_no_import_cycle_between_modules() -> None:
    known = all_modules()
    graph = {
        name: set(imported_modules(path, known)) - {name}
        for name, path in known.items()
        # a package's __init__ is imported with any of its modules: its own imports only count
    }
    cycles = []
    state: dict[str, int] = {}  # 1: on the stack, 2: done

    def visit(name: str, stack: list[str]) -> None:
        state[name] = 1
        stack.append(name)
        for other in sorted(graph[name]):
            if state.get(other) == 1:
                cycles.append(" -> ".join(stack[stack.index(other) :] + [other]))
            elif other not in state:
                visit(other, stack)
        stack.pop()
        state[name] = 2

    for name in sorted(graph):
        if name not in state:
            visit(name, [])
    assert not cycles, "import cycles between modules:\n" + "\n".join(cycles)


def test_the_import_cycle_check_finds_one(tmp_path: Path) -> None:
    """The checker above on two modules that import each other (one of them lazily)."""
    a, b = tmp_path / "a.py", tmp_path / "b.py"
    a.write_text("from pkg.b import g\n")
    b.write_text("def g():\n    from pkg.a import f\n")
    known = {"pkg.a": a, "pkg.b": b}
    assert set(imported_modules(a, known)) == {"pkg.b"}
    assert set(imported_modules(b, known)) == {"pkg.a"}


def test_no_module_imports_a_private_name_of_another() -> None:
    known = all_modules()
    wrong = []
    for name, path in known.items():
        for module, names in imported_modules(path, known).items():
            private = sorted(n for n in names if n.startswith("_"))
            if private:
                wrong.append(f"{name} imports {private} from {module}")
    assert not wrong, "\n".join(wrong)


def private_module_imports(known: dict[str, Path]) -> list[str]:
    """``importer imports M`` for each module M with a private part (``pkg._fast``,
    ``pkg._sub.mod``) that a module of another package imports, in any of the import forms
    (``import pkg._fast``, ``from pkg import _fast``, ``from pkg._fast import f``)."""
    wrong = []
    for name, path in known.items():
        for module in imported_modules(path, known):
            private = any(part.startswith("_") for part in module.split("."))
            if private and module.split(".")[0] != name.split(".")[0]:
                wrong.append(f"{name} imports {module}")
    return wrong


def test_no_module_imports_another_packages_private_module() -> None:
    wrong = private_module_imports(all_modules())
    assert not wrong, "private modules of another package:\n" + "\n".join(wrong)


def test_the_private_module_check_finds_them(tmp_path: Path) -> None:
    """The checker above on each import form, from another package and from the module's own."""
    (tmp_path / "__init__.py").write_text("")
    (tmp_path / "_fast.py").write_text("def f():\n    pass\n")
    forms = ["from pkg import _fast\n", "import pkg._fast\n", "from pkg._fast import f\n"]
    known = {"pkg": tmp_path / "__init__.py", "pkg._fast": tmp_path / "_fast.py"}
    for i, text in enumerate(forms):
        for package in ("other", "pkg"):
            (tmp_path / f"{package}{i}.py").write_text(text)
            known[f"{package}.m{i}"] = tmp_path / f"{package}{i}.py"
    assert sorted(private_module_imports(known)) == [
        f"other.m{i} imports pkg._fast" for i in range(len(forms))
    ]


def test_the_arrows_have_no_cycle() -> None:
    seen: dict[str, int] = {}

    def depth(package: str, stack: tuple[str, ...] = ()) -> int:
        assert package not in stack, f"cycle: {' -> '.join(stack + (package,))}"
        if package not in seen:
            seen[package] = 1 + max(
                (depth(d, stack + (package,)) for d in ALLOWED[package]), default=0
            )
        return seen[package]

    for package in ALLOWED:
        depth(package)
    assert seen["delta_studies"] == max(seen.values())


@pytest.mark.parametrize("package", PACKAGES)
def test_package_xml_declares_what_the_code_imports(package: str) -> None:
    keys, comments = declared(package)
    stdlib = set(__import__("sys").stdlib_module_names)
    missing = []
    for name, path in modules(package).items():
        for top in imported_top_levels(path) - stdlib - {package}:
            key = KEYS.get(top, top)
            if key is None:
                continue
            if key not in keys and key not in comments:
                missing.append(f"{name} imports {top} (key {key})")
    assert not missing, f"{package}/package.xml lacks:\n" + "\n".join(missing)


def test_nothing_changes_sys_path() -> None:
    pattern = re.compile(r"sys\.path\s*(\.(insert|append|extend)\b|\[.*\]\s*=|\s*[+]?=)")
    offenders = []
    for folder in ("src", "scripts", "tests"):
        for path in sorted((REPO / folder).rglob("*")):
            if (
                not path.is_file()
                or "__pycache__" in path.parts
                or path.suffix in (".pyc", ".yaml")
            ):
                continue
            for number, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
                if pattern.search(line) and "pattern = re.compile" not in line:
                    offenders.append(f"{path.relative_to(REPO)}:{number}: {line.strip()}")
    assert not offenders, "\n".join(offenders)


@pytest.mark.parametrize("package", PACKAGES)
def test_setup_py_installs_nothing_from_outside_the_package(package: str) -> None:
    assert "../" not in (SRC / package / "setup.py").read_text()


def _executables_named_in_readme() -> list[tuple[str, str]]:
    text = (REPO / "README.md").read_text()
    return sorted(set(re.findall(r"ros2 run (delta_\w+) (\w+)", text)))


def test_the_readme_names_an_executable_of_every_node_package() -> None:
    named = {package for package, _ in _executables_named_in_readme()}
    assert named >= set(PACKAGES) - {"delta_ros", "delta_protocol"}  # no executables


@pytest.mark.parametrize("package,executable", _executables_named_in_readme())
def test_readme_executables_are_in_the_ament_index(package: str, executable: str) -> None:
    ament = pytest.importorskip("ament_index_python.packages")
    prefix = Path(ament.get_package_prefix(package))
    exe = prefix / "lib" / package / executable
    assert exe.is_file(), f"ros2 run {package} {executable}: no {exe}"


def test_every_package_is_in_the_ament_index() -> None:
    ament = pytest.importorskip("ament_index_python.packages")
    assert set(PACKAGES) <= set(ament.get_packages_with_prefixes())


def test_launch_file_is_installed_and_declares_described_arguments() -> None:
    ament = pytest.importorskip("ament_index_python.packages")
    installed = (
        Path(ament.get_package_share_directory("delta_bringup")) / "launch" / "delta.launch.py"
    )
    assert installed.is_file()
    tree = ast.parse(installed.read_text())
    declared_arguments = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and getattr(node.func, "id", "") == "DeclareLaunchArgument":
            name = node.args[0].value
            kwargs = {k.arg: k.value for k in node.keywords}
            description = kwargs.get("description")
            declared_arguments[name] = (
                description.value if isinstance(description, ast.Constant) else ""
            )
    assert set(declared_arguments) >= {"scenario", "controller", "mode", "duration", "record"}
    for name, description in declared_arguments.items():
        assert len(description) > 10, f"launch argument {name} has no description"


def test_the_architecture_page_names_every_package():
    """docs/architecture.md is the map a newcomer reads first: every package of src/ is on it."""
    root = Path(__file__).resolve().parents[2]
    page = (root / "docs" / "architecture.md").read_text()
    packages = sorted(
        p.parent.name for p in (root / "src").glob("*/package.xml") if p.parent.name != "vendor"
    )
    assert len(packages) >= 9, packages
    missing = [name for name in packages if f"`{name}`" not in page]
    assert not missing, f"docs/architecture.md does not name: {missing}"
