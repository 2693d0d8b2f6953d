"""The generated robot description and its frames.

- The URDF parses with urdf-parser-py (the ROS project's parser, from the package index), is a
  tree rooted at ``base``, names joint1..3 as /joint_states does, and carries the plant's
  geometry and masses.
- The frames, composed down the tree from the transforms the plant publishes: the platform
  frame equals the forward kinematics (position, and the base's orientation), and each forearm
  frame starts at its elbow (DeltaKinematics.elbows) and reaches its platform joint p + r u_i
  along its x axis, to round-off, over many poses.
- Physics tools can load it: every link but the root has a mass and an inertia tensor that
  is positive definite and satisfies the triangle inequality (checked here by hand, for the
  default robot and with a payload), each link's collision shapes are its visuals, and MuJoCo's
  URDF import (when the ``mujoco`` package is installed; not a requirement) compiles it into a
  model with the plant's masses.
- The shipped urdf/delta.urdf is the generator's output for config/robot.yaml.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from delta_sim.description import DeltaDescription, quaternion_xyzw, rpy_matrix
from delta_sim.kinematics import DeltaKinematics
from delta_sim.params import default_robot_params

urdf = pytest.importorskip("urdf_parser_py.urdf")

REPO = Path(__file__).resolve().parents[2]
P = default_robot_params()
D = DeltaDescription(P)
KIN = DeltaKinematics(P)


def poses(n: int = 300, seed: int = 3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        p = np.array([rng.uniform(-0.4, 0.4), rng.uniform(-0.4, 0.4), rng.uniform(-1.25, -0.8)])
        if KIN.is_reachable(p):
            out.append(KIN.inverse(p))
    return np.array(out)


THETAS = poses()


def parsed():
    return urdf.URDF.from_xml_string(D.urdf())


def test_urdf_parses_as_a_tree_rooted_at_base_with_the_joint_names() -> None:
    robot = parsed()
    assert robot.get_root() == "base"
    names = [j.name for j in robot.joints]
    assert {"joint1", "joint2", "joint3"} <= set(names)
    children = [j.child for j in robot.joints]
    assert len(children) == len(set(children)), "a link with two parents is not a tree"
    assert set(children) | {"base"} == {link.name for link in robot.links}
    for name in ("joint1", "joint2", "joint3"):
        joint = robot.joint_map[name]
        assert joint.type == "revolute"
        assert joint.limit.lower == pytest.approx(P.joint_min_rad)
        assert joint.limit.upper == pytest.approx(P.joint_max_rad)
        assert joint.limit.effort == pytest.approx(P.torque_limit_nm)
        assert joint.dynamics.damping == pytest.approx(P.viscous_friction_nms_per_rad)


def test_urdf_carries_the_plants_geometry_and_masses() -> None:
    robot = parsed()
    link = robot.link_map
    total = sum(lk.inertial.mass for lk in robot.links if lk.inertial is not None)
    expected = 3 * (P.upper_arm_mass_kg + P.forearm_mass_kg + P.elbow_mass_kg) + (
        P.platform_mass_kg + P.payload_mass_kg
    )
    assert total == pytest.approx(expected, rel=1e-12)
    arm = link["upper_arm1"].inertial
    # inertia about the joint axis (y) with the parallel-axis term: the plant's I_arm about axis
    about_axis = arm.inertia.iyy + arm.mass * arm.origin.xyz[0] ** 2
    assert about_axis == pytest.approx(P.arm_inertia_axis_kgm2, rel=1e-12)
    forearm = link["forearm2"].inertial
    assert forearm.inertia.iyy == pytest.approx(
        P.forearm_mass_kg * P.forearm_length_m**2 / 12, rel=1e-12
    )
    for i in (1, 2, 3):
        phi = 2 * math.pi * (i - 1) / 3
        origin = robot.joint_map[f"joint{i}"].origin.xyz
        np.testing.assert_allclose(
            origin,
            [P.base_radius_m * math.cos(phi), P.base_radius_m * math.sin(phi), 0],
            atol=1e-12,
        )
        assert robot.joint_map[f"elbow{i}_swing"].origin.xyz[0] == pytest.approx(
            P.upper_arm_length_m
        )
    assert robot.joint_map["wrist1_tilt"].origin.xyz[0] == pytest.approx(P.forearm_length_m)
    assert robot.joint_map["platform_fixed"].origin.xyz[0] == pytest.approx(-P.platform_radius_m)


@pytest.mark.parametrize("payload_kg", [0.0, 2.0])
def test_every_moving_link_has_a_physical_inertia(payload_kg: float) -> None:
    """A mass > 0 and an inertia tensor (about the centre of mass, as read back from the URDF)
    that is symmetric, positive definite and satisfies the triangle inequality
    I_a + I_b >= I_c of its principal moments, on every link but the root."""
    description = DeltaDescription(P.with_payload(payload_kg))
    robot = urdf.URDF.from_xml_string(description.urdf())
    moving = {j.child for j in robot.joints}
    assert moving == {link.name for link in robot.links} - {"base"}
    for link in robot.links:
        if link.name == "base":
            continue
        assert link.inertial is not None, f"{link.name} has no <inertial>"
        assert link.inertial.mass > 0, link.name
        i = link.inertial.inertia
        tensor = np.array(
            [[i.ixx, i.ixy, i.ixz], [i.ixy, i.iyy, i.iyz], [i.ixz, i.iyz, i.izz]], dtype=float
        )
        principal = np.linalg.eigvalsh(tensor)
        assert principal.min() > 0, f"{link.name}: inertia not positive definite: {principal}"
        a, b, c = principal
        assert a + b >= c * (1 - 1e-12), f"{link.name}: triangle inequality fails: {principal}"
    # the mass that translates with the platform (the platform and the parts at P_1) is m_p
    translating = sum(robot.link_map[n].inertial.mass for n in ("platform", "wrist1"))
    translating += robot.link_map["platform_mount1"].inertial.mass
    assert translating == pytest.approx(P.with_payload(payload_kg).moving_mass_kg, rel=1e-12)
    tensors = description.inertia_tensors()
    assert set(tensors) == moving
    for name, (mass, tensor) in tensors.items():
        assert mass == pytest.approx(robot.link_map[name].inertial.mass, rel=1e-12)
        assert np.all(np.linalg.eigvalsh(tensor) > 0)


def test_each_links_collision_shapes_are_its_visuals() -> None:
    robot = parsed()
    for link in robot.links:
        assert link.visuals, f"{link.name} draws nothing"
        assert len(link.collisions) == len(link.visuals), link.name
        for visual, collision in zip(link.visuals, link.collisions):
            assert type(collision.geometry) is type(visual.geometry)
            assert vars(collision.geometry) == vars(visual.geometry)
            assert collision.origin.xyz == visual.origin.xyz
            assert collision.origin.rpy == visual.origin.rpy


def test_mujoco_loads_the_urdf_with_the_plants_masses() -> None:
    """MuJoCo's URDF import refuses a degenerate inertia ("inertia must have positive
    eigenvalues") or a massless moving body; the shipped file loads and steps."""
    mujoco = pytest.importorskip("mujoco")
    shipped = REPO / "src" / "delta_description" / "urdf" / "delta.urdf"
    for text in (D.urdf(), shipped.read_text()):
        model = mujoco.MjModel.from_xml_string(text)
        assert model.njnt == len(D.moving)
        assert {model.joint(j).name for j in range(model.njnt)} == {j.name for j in D.moving}
        expected = 3 * (P.upper_arm_mass_kg + P.forearm_mass_kg + P.elbow_mass_kg) + (
            P.moving_mass_kg
        )
        assert float(np.sum(model.body_mass)) == pytest.approx(expected, rel=1e-9)
        assert np.all(model.body_inertia[1:] > 0)  # body 0 is the world (with the base)
        assert model.ngeom >= sum(len(link.visuals) for link in D.links)
        data = mujoco.MjData(model)
        for _ in range(50):
            mujoco.mj_step(model, data)
        assert np.all(np.isfinite(data.qpos))


def _compose(theta: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Link poses in base composed here, from the transforms as /tf carries them (as
    quaternions), in the order a TF listener may receive them (reversed)."""

    def matrix(q: np.ndarray) -> np.ndarray:
        x, y, z, w = q
        return np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
            ]
        )

    edges = {
        j.child: (j.parent, matrix(quaternion_xyzw(r)), t)
        for j, r, t in reversed(D.transforms(theta) + D.static_transforms())
    }
    out = {"base": (np.eye(3), np.zeros(3))}

    def pose(frame: str) -> tuple[np.ndarray, np.ndarray]:
        if frame not in out:
            parent, r, t = edges[frame]
            pr, pt = pose(parent)
            out[frame] = (pr @ r, pt + pr @ t)
        return out[frame]

    for frame in edges:
        pose(frame)
    return out


def test_platform_frame_is_the_forward_kinematics() -> None:
    worst_p = worst_r = 0.0
    for theta in THETAS:
        frames = _compose(theta)
        rotation, position = frames["platform"]
        worst_p = max(worst_p, float(np.max(np.abs(position - KIN.forward(theta)))))
        worst_r = max(worst_r, float(np.max(np.abs(rotation - np.eye(3)))))
    assert worst_p < 1e-12
    assert worst_r < 1e-12


def test_each_forearm_frame_joins_its_elbow_to_its_platform_joint() -> None:
    worst = 0.0
    for theta in THETAS:
        frames = _compose(theta)
        p = KIN.forward(theta)
        elbows = KIN.elbows(theta)
        for i in range(3):
            rotation, origin = frames[f"forearm{i + 1}"]
            ball = p + P.platform_radius_m * KIN.u[i]
            worst = max(worst, float(np.max(np.abs(origin - elbows[i]))))
            far_end = origin + P.forearm_length_m * rotation[:, 0]
            worst = max(worst, float(np.max(np.abs(far_end - ball))))
            # the upper arm's x axis reaches the elbow too
            arm_r, arm_o = frames[f"upper_arm{i + 1}"]
            worst = max(
                worst,
                float(np.max(np.abs(arm_o + P.upper_arm_length_m * arm_r[:, 0] - elbows[i]))),
            )
    assert worst < 1e-12


def test_link_poses_agree_with_the_urdf_read_back() -> None:
    """The poses the figure draws (DeltaDescription.link_poses) from the parsed URDF's own
    origins and axes, composed independently."""
    robot = parsed()
    theta = THETAS[7]
    q = D.joint_positions(theta)
    out = {"base": (np.eye(3), np.zeros(3))}
    pending = list(robot.joints)
    while pending:
        joint = pending.pop(0)
        if joint.parent not in out:
            pending.append(joint)
            continue
        r = rpy_matrix(joint.origin.rpy)
        if joint.type != "fixed":
            axis = np.asarray(joint.axis, dtype=float)
            k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
            angle = q[joint.name]
            r = r @ (np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k)
        pr, pt = out[joint.parent]
        out[joint.child] = (pr @ r, pt + pr @ np.asarray(joint.origin.xyz))
    mine = D.link_poses(theta)
    for name, (r, t) in out.items():
        np.testing.assert_allclose(mine[name][0], r, atol=1e-12)
        np.testing.assert_allclose(mine[name][1], t, atol=1e-12)


def test_quaternion_round_trip_on_hard_rotations() -> None:
    rng = np.random.default_rng(0)
    for rpy in [(math.pi, 0, 0), (0, math.pi, 0), (0, 0, math.pi), *rng.uniform(-3, 3, (50, 3))]:
        r = rpy_matrix(rpy)
        x, y, z, w = quaternion_xyzw(r)
        assert w >= 0
        assert math.isclose(x * x + y * y + z * z + w * w, 1.0, rel_tol=1e-12)
        # v' = q v q*, for v = each axis
        for axis in np.eye(3):
            u = np.array([x, y, z])
            rotated = axis + 2 * w * np.cross(u, axis) + 2 * np.cross(u, np.cross(u, axis))
            np.testing.assert_allclose(rotated, r @ axis, atol=1e-12)


def test_shipped_urdf_is_the_generators_output() -> None:
    shipped = REPO / "src" / "delta_description" / "urdf" / "delta.urdf"
    assert shipped.read_text() == D.urdf(), (
        "urdf/delta.urdf is stale: ros2 run delta_description urdf > "
        "src/delta_description/urdf/delta.urdf"
    )


@pytest.mark.parametrize("executable", ["urdf", "live_view"])
def test_new_executables_answer_help_and_start_nothing(executable: str, tmp_path: Path) -> None:
    import subprocess

    ament = pytest.importorskip("ament_index_python.packages")
    exe = Path(ament.get_package_prefix("delta_description")) / "lib" / "delta_description"
    done = subprocess.run(
        [str(exe / executable), "--help"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 0, done.stderr
    assert "usage" in done.stdout.lower() or "Parameters" in done.stdout
    assert not list(tmp_path.iterdir()), "--help created files"
    assert "live view:" not in done.stdout + done.stderr  # no server started


def test_the_foxglove_layout_names_only_topics_a_bag_or_the_live_view_has() -> None:
    import json
    import re

    from delta_description.live_node import ERROR_TOPIC, LATCHED, SAMPLED
    from delta_protocol.recorders import PROJECT_TOPICS

    layout = json.loads((REPO / "src/delta_description/foxglove/delta_layout.json").read_text())
    scripts = layout["userNodes"].values()
    outputs = set()
    for script in scripts:
        source = script["sourceCode"]
        outputs.add(re.search(r'export const output = "([^"]+)"', source).group(1))
        inputs = re.search(r"export const inputs = \[([^\]]*)\]", source).group(1)
        for topic in re.findall(r'"([^"]+)"', inputs):
            assert topic in PROJECT_TOPICS, f"a user script reads {topic}, which no bag holds"
    assert all(o.startswith("/studio_script/") for o in outputs)
    known = set(PROJECT_TOPICS) | set(LATCHED) | set(SAMPLED) | {ERROR_TOPIC} | outputs
    named = set()
    for config in layout["configById"].values():
        for path in config.get("paths", []):
            named.add(re.match(r"(/[^.]+)\.", path["value"]).group(1))
        named.update(t for t, v in config.get("topics", {}).items() if v.get("visible"))
    assert named, "the layout names no topic"
    assert named <= known, f"unknown topics in the layout: {sorted(named - known)}"

    # every panel of the layout tree has a configuration
    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(node["second"])

    assert set(leaves(layout["layout"])) == set(layout["configById"])
