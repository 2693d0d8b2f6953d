"""The robot description (URDF) generated from :class:`~delta_sim.params.RobotParams`, and the
frame transforms of every link from the joint angles (pure: no rclpy, no messages).

The URDF tree is cut as usual for a parallel robot: chain 1 carries the platform, chains 2 and 3
end at their forearms, and the passive joints' values come from the plant's kinematics
(:class:`~delta_sim.kinematics.DeltaKinematics`), never from a solver of the tree. A revolute
joint's transform is ``T(origin) Rot(axis, q)``; frame names are link names::

    base                                       z up, base plane z = 0 (docs/model.md section 1)
     +- joint{i}        revolute, axis y       upper_arm{i}  origin R u_i, yaw phi_i; q = theta_i
     |   +- elbow{i}_swing   revolute, axis y  elbow{i}      origin (L, 0, 0);  q = alpha_i
     |       +- elbow{i}_tilt revolute, axis z forearm{i}    q = beta_i
     |           (chain 1 only)
     |           +- wrist1_tilt  revolute, axis z   wrist1           origin (l, 0, 0); q = -beta_1
     |               +- wrist1_swing revolute, axis y platform_mount1  q = -(theta_1 + alpha_1)
     |                   +- platform_fixed fixed      platform   origin (-r, 0, 0), yaw -phi_1

with beta_i = asin(d_y) and alpha_i = atan2(-d_z, d_x), d = (P_i - E_i) / l in the upper-arm
frame (:meth:`DeltaDescription.joint_positions`); the platform only translates. Masses and
inertias follow the plant's model, the drawn shapes' where it has none (``WRIST_PART_MASS_KG``
on each of wrist1 and platform_mount1); collision shapes are the visuals; friction goes in each
active joint's <dynamics>, the gear ratio in a <transmission>. The derivation and the mass
table: docs/visualization.md, "The robot description".
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from delta_sim.joints import JOINTS
from delta_sim.kinematics import CHAIN_AZIMUTHS_RAD, DeltaKinematics
from delta_sim.params import RobotParams

__all__ = [
    "ROOT_FRAME",
    "PLATFORM_FRAME",
    "WRIST_PART_MASS_KG",
    "JointSpec",
    "LinkSpec",
    "DeltaDescription",
]

ROOT_FRAME = "base"
"""The root frame: the frame of /platform_pose, /platform_reference and /robot_markers."""
PLATFORM_FRAME = "platform"

# Visual sizes [m]: drawing only, not part of the model (kinematics and dynamics ignore them).
_ARM_WIDTH = 0.06
_FOREARM_RADIUS = 0.012
_PLATE_THICKNESS = 0.03
_MOTOR_RADIUS = 0.07
_MOTOR_LENGTH = 0.16
_ELBOW_RADIUS = 0.035
_PLATFORM_RIM = 0.02  # the drawn platform disc's radius beyond r [m]
_WRIST_RADIUS = 0.02  # the ball-joint parts at P_1 (wrist1, platform_mount1) [m]
WRIST_PART_MASS_KG = 0.01
"""Mass [kg] of the platform's m_p placed at P_1 on each of wrist1 and platform_mount1."""
_VELOCITY_LIMIT_RAD_S = 100.0  # URDF requires one; the plant imposes none


@dataclass(frozen=True)
class JointSpec:
    """One URDF joint: ``T(parent -> child) = T(xyz, rpy) Rot(axis, q)``."""

    name: str
    kind: str  # "revolute" or "fixed"
    parent: str
    child: str
    xyz: tuple[float, float, float]  # origin translation in the parent frame [m]
    rpy: tuple[float, float, float]  # origin roll, pitch, yaw [rad]
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    lower: float = -math.pi  # [rad]
    upper: float = math.pi  # [rad]
    effort: float = 0.0  # [N m]; 0 for a passive joint


@dataclass(frozen=True)
class Visual:
    """A link's shape: ``shape`` "box" (size), "cylinder" (radius, length along the shape's z)
    or "sphere" (radius), placed at xyz/rpy in the link frame."""

    shape: str
    size: tuple[float, ...]
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    material: str


@dataclass(frozen=True)
class LinkSpec:
    """One URDF link: mass [kg] at ``com`` (link frame) with the diagonal inertia about it
    (ixx, iyy, izz) [kg m^2]; ``mass`` None: no <inertial> (only the root, which does not move)."""

    name: str
    mass: float | None = None
    com: tuple[float, float, float] = (0.0, 0.0, 0.0)
    inertia: tuple[float, float, float] = (0.0, 0.0, 0.0)
    visuals: tuple[Visual, ...] = ()


MATERIALS = {
    "base": (0.55, 0.57, 0.60, 1.0),
    "motor": (0.20, 0.22, 0.25, 1.0),
    "arm": (0.95, 0.55, 0.10, 1.0),
    "forearm": (0.20, 0.55, 0.90, 1.0),
    "platform": (0.15, 0.70, 0.35, 1.0),
}


def axis_rotation(axis: NDArray[np.float64], angle: float) -> NDArray[np.float64]:
    """Rotation matrix about a unit ``axis`` by ``angle`` [rad] (Rodrigues)."""
    x, y, z = axis
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)


def rpy_matrix(rpy: ArrayLike) -> NDArray[np.float64]:
    """URDF's fixed-axis roll-pitch-yaw: ``Rz(yaw) Ry(pitch) Rx(roll)``."""
    roll, pitch, yaw = (float(v) for v in rpy)
    ex, ey, ez = np.eye(3)
    return axis_rotation(ez, yaw) @ axis_rotation(ey, pitch) @ axis_rotation(ex, roll)


def quaternion_xyzw(rotation: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unit quaternion (x, y, z, w), w >= 0, of a rotation matrix (Shepperd's method)."""
    m = rotation
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0.0:
        s = 2.0 * math.sqrt(1.0 + trace)
        q = np.array(
            [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s]
        )
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
        q = np.zeros(4)
        q[i] = 0.25 * s
        q[j] = (m[j, i] + m[i, j]) / s
        q[k] = (m[k, i] + m[i, k]) / s
        q[3] = (m[k, j] - m[j, k]) / s
    q /= np.linalg.norm(q)
    return -q if q[3] < 0.0 else q


def _sphere_inertia(mass: float, radius: float) -> tuple[float, float, float]:
    """Principal inertias of a solid sphere, 2/5 m r^2 about each axis [kg m^2]."""
    i = 0.4 * mass * radius * radius
    return (i, i, i)


class DeltaDescription:
    """The URDF tree of a Delta robot (module docstring) and its link frames at a pose.

    Parameters
    ----------
    params : RobotParams
        Geometry, masses, inertias, friction, limits.
    name : str, optional
        The URDF's robot name.
    """

    def __init__(self, params: RobotParams, name: str = "delta") -> None:
        self.params = params
        self.name = name
        self.kinematics = DeltaKinematics(params)
        self.joints: tuple[JointSpec, ...] = self._joints()
        self.links: tuple[LinkSpec, ...] = self._links()
        self.moving = tuple(j for j in self.joints if j.kind != "fixed")
        self.fixed = tuple(j for j in self.joints if j.kind == "fixed")

    # ------------------------------------------------------------------ the tree
    def _joints(self) -> tuple[JointSpec, ...]:
        P = self.params
        out = []
        for i, (joint, phi) in enumerate(zip(JOINTS, CHAIN_AZIMUTHS_RAD), start=1):
            out.append(
                JointSpec(
                    joint,
                    "revolute",
                    ROOT_FRAME,
                    f"upper_arm{i}",
                    (P.base_radius_m * math.cos(phi), P.base_radius_m * math.sin(phi), 0.0),
                    (0.0, 0.0, float(phi)),
                    (0.0, 1.0, 0.0),
                    P.joint_min_rad,
                    P.joint_max_rad,
                    P.torque_limit_nm,
                )
            )
            out.append(
                JointSpec(
                    f"elbow{i}_swing",
                    "revolute",
                    f"upper_arm{i}",
                    f"elbow{i}",
                    (P.upper_arm_length_m, 0.0, 0.0),
                    (0.0, 0.0, 0.0),
                    (0.0, 1.0, 0.0),
                )
            )
            out.append(
                JointSpec(
                    f"elbow{i}_tilt",
                    "revolute",
                    f"elbow{i}",
                    f"forearm{i}",
                    (0.0, 0.0, 0.0),
                    (0.0, 0.0, 0.0),
                    (0.0, 0.0, 1.0),
                    -math.pi / 2,
                    math.pi / 2,
                )
            )
        out += [
            JointSpec(
                "wrist1_tilt",
                "revolute",
                "forearm1",
                "wrist1",
                (P.forearm_length_m, 0.0, 0.0),
                (0.0, 0.0, 0.0),
                (0.0, 0.0, 1.0),
                -math.pi / 2,
                math.pi / 2,
            ),
            JointSpec(
                "wrist1_swing",
                "revolute",
                "wrist1",
                "platform_mount1",
                (0.0, 0.0, 0.0),
                (0.0, 0.0, 0.0),
                (0.0, 1.0, 0.0),
            ),
            JointSpec(
                "platform_fixed",
                "fixed",
                "platform_mount1",
                PLATFORM_FRAME,
                (-P.platform_radius_m, 0.0, 0.0),
                (0.0, 0.0, -float(CHAIN_AZIMUTHS_RAD[0])),
            ),
        ]
        return tuple(out)

    def _links(self) -> tuple[LinkSpec, ...]:
        P = self.params
        R, r, L, lf = (
            P.base_radius_m,
            P.platform_radius_m,
            P.upper_arm_length_m,
            P.forearm_length_m,
        )
        half_pi = math.pi / 2
        base_visuals = [
            Visual(
                "cylinder",
                (R + 0.5 * _MOTOR_LENGTH, _PLATE_THICKNESS),
                (0.0, 0.0, 0.5 * _PLATE_THICKNESS + _MOTOR_RADIUS),
                (0.0, 0.0, 0.0),
                "base",
            )
        ]
        for phi in CHAIN_AZIMUTHS_RAD:  # the motor and gearbox of each chain, along t_i
            base_visuals.append(
                Visual(
                    "cylinder",
                    (_MOTOR_RADIUS, _MOTOR_LENGTH),
                    (R * math.cos(phi), R * math.sin(phi), 0.0),
                    (half_pi, 0.0, float(phi)),
                    "motor",
                )
            )
        links = [LinkSpec(ROOT_FRAME, visuals=tuple(base_visuals))]
        m_arm, m_f, m_e = P.upper_arm_mass_kg, P.forearm_mass_kg, P.elbow_mass_kg
        i_arm = P.upper_arm_inertia_com_kgm2
        for i in (1, 2, 3):
            links.append(
                LinkSpec(
                    f"upper_arm{i}",
                    m_arm,
                    (P.upper_arm_com_m, 0.0, 0.0),
                    # about its length (x) the drawn box's cross-section; about the joint axis
                    # (y) the plant's I_arm,cm, and the same about z
                    (m_arm * _ARM_WIDTH**2 / 6.0, i_arm, i_arm),
                    (
                        Visual(
                            "box",
                            (L, _ARM_WIDTH, _ARM_WIDTH),
                            (0.5 * L, 0.0, 0.0),
                            (0.0, 0.0, 0.0),
                            "arm",
                        ),
                    ),
                )
            )
            links.append(
                LinkSpec(
                    f"elbow{i}",
                    m_e,
                    inertia=_sphere_inertia(m_e, _ELBOW_RADIUS),
                    visuals=(
                        Visual("sphere", (_ELBOW_RADIUS,), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), "arm"),
                    ),
                )
            )
            links.append(
                LinkSpec(
                    f"forearm{i}",
                    m_f,
                    (0.5 * lf, 0.0, 0.0),
                    # the thin rod across (the plant's), the drawn cylinder about its length
                    (0.5 * m_f * _FOREARM_RADIUS**2, m_f * lf * lf / 12.0, m_f * lf * lf / 12.0),
                    (
                        Visual(
                            "cylinder",
                            (_FOREARM_RADIUS, lf),
                            (0.5 * lf, 0.0, 0.0),
                            (0.0, half_pi, 0.0),
                            "forearm",
                        ),
                    ),
                )
            )
        m_w = self.wrist_part_mass_kg
        m_plate = P.moving_mass_kg - 2.0 * m_w
        plate_r, plate_t = r + _PLATFORM_RIM, _PLATE_THICKNESS
        plate_across = m_plate * (3.0 * plate_r**2 + plate_t**2) / 12.0
        for name in ("wrist1", "platform_mount1"):
            links.append(
                LinkSpec(
                    name,
                    m_w,
                    inertia=_sphere_inertia(m_w, _WRIST_RADIUS),
                    visuals=(
                        Visual(
                            "sphere", (_WRIST_RADIUS,), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), "platform"
                        ),
                    ),
                )
            )
        links.append(
            LinkSpec(
                PLATFORM_FRAME,
                m_plate,
                inertia=(plate_across, plate_across, 0.5 * m_plate * plate_r**2),
                visuals=(
                    Visual(
                        "cylinder",
                        (plate_r, plate_t),
                        (0.0, 0.0, 0.0),
                        (0.0, 0.0, 0.0),
                        "platform",
                    ),
                ),
            )
        )
        return tuple(links)

    @property
    def wrist_part_mass_kg(self) -> float:
        """Mass [kg] of m_p on each of wrist1 and platform_mount1: ``WRIST_PART_MASS_KG``, at
        most 1 % of the translating mass m_p (so the platform keeps 98 % of it or more)."""
        return min(WRIST_PART_MASS_KG, 0.01 * self.params.moving_mass_kg)

    def inertia_tensors(self) -> dict[str, tuple[float, NDArray[np.float64]]]:
        """Link name -> (mass [kg], inertia tensor (3, 3) about the centre of mass [kg m^2]) of
        every link with an <inertial>."""
        return {
            link.name: (float(link.mass), np.diag(np.asarray(link.inertia, dtype=float)))
            for link in self.links
            if link.mass is not None
        }

    # ------------------------------------------------------------------ joint values
    def joint_positions(self, theta: ArrayLike, p: ArrayLike | None = None) -> dict[str, float]:
        """Every moving joint's value [rad]: the active ``theta`` and the passive ones.

        Parameters
        ----------
        theta : array_like, shape (3,)
            Joint angles [rad].
        p : array_like, shape (3,), optional
            Platform position [m]; default FK(theta) (pass it when it is already known).

        Raises
        ------
        UnreachableError, SingularityError
            From the forward kinematics, when ``p`` is not given.
        """
        kin = self.kinematics
        th = np.asarray(theta, dtype=float)
        pos = kin.forward(th) if p is None else np.asarray(p, dtype=float)
        elbows = kin.elbows(th)
        out: dict[str, float] = {}
        for i in range(3):
            d_world = (pos + kin.r * kin.u[i] - elbows[i]) / kin.l
            c, s = math.cos(th[i]), math.sin(th[i])
            # world -> arm frame: R_y(theta)^T [u t e_z]^T
            dx0, dy0, dz0 = d_world @ kin.u[i], d_world @ kin.t[i], d_world[2]
            dx, dz = c * dx0 - s * dz0, s * dx0 + c * dz0
            alpha = math.atan2(-dz, dx)
            beta = math.asin(max(-1.0, min(1.0, dy0)))
            out[JOINTS[i]] = float(th[i])
            out[f"elbow{i + 1}_swing"] = alpha
            out[f"elbow{i + 1}_tilt"] = beta
            if i == 0:
                out["wrist1_tilt"] = -beta
                out["wrist1_swing"] = -(float(th[0]) + alpha)
        return out

    # ------------------------------------------------------------------ transforms
    @staticmethod
    def joint_transform(
        joint: JointSpec, q: float = 0.0
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(rotation (3, 3), translation (3,)) of ``joint``'s child frame in its parent frame."""
        rotation = rpy_matrix(joint.rpy)
        if joint.kind != "fixed":
            rotation = rotation @ axis_rotation(np.asarray(joint.axis, dtype=float), q)
        return rotation, np.asarray(joint.xyz, dtype=float)

    def transforms(
        self, theta: ArrayLike, p: ArrayLike | None = None
    ) -> list[tuple[JointSpec, NDArray[np.float64], NDArray[np.float64]]]:
        """(joint, rotation, translation) parent -> child of every moving joint (the /tf set)."""
        q = self.joint_positions(theta, p)
        return [(j, *self.joint_transform(j, q[j.name])) for j in self.moving]

    def static_transforms(self) -> list[tuple[JointSpec, NDArray[np.float64], NDArray[np.float64]]]:
        """(joint, rotation, translation) of every fixed joint (the /tf_static set)."""
        return [(j, *self.joint_transform(j)) for j in self.fixed]

    def link_poses(
        self, theta: ArrayLike, p: ArrayLike | None = None
    ) -> dict[str, tuple[NDArray[np.float64], NDArray[np.float64]]]:
        """Every link's (rotation, position) in the base frame, composed down the tree."""
        poses = {ROOT_FRAME: (np.eye(3), np.zeros(3))}
        for joint, rotation, translation in self.transforms(theta, p) + self.static_transforms():
            parent_r, parent_t = poses[joint.parent]  # the joints are listed parents first
            poses[joint.child] = (parent_r @ rotation, parent_t + parent_r @ translation)
        return poses

    # ------------------------------------------------------------------ URDF text
    def urdf(self) -> str:
        """The URDF document (UTF-8 XML text) of this robot."""
        robot = ET.Element("robot", name=self.name)
        robot.append(
            ET.Comment(
                " generated by delta_sim.description from the robot parameters "
                "(config/robot.yaml); do not edit "
            )
        )
        for name, rgba in MATERIALS.items():
            material = ET.SubElement(robot, "material", name=name)
            ET.SubElement(material, "color", rgba=_fmt(rgba))
        for link in self.links:
            _add_link(robot, link)
        for joint in self.joints:
            _add_joint(robot, joint, self.params)
        _add_transmissions(robot, self.params)
        ET.indent(robot, space="  ")
        return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"


# ---------------------------------------------------------------------- URDF elements
def _fmt(values: tuple[float, ...]) -> str:
    """Numbers as URDF attribute text: space-separated, 12 significant digits."""
    return " ".join(f"{v:.12g}" for v in values)


def _add_link(robot: ET.Element, link: LinkSpec) -> None:
    """``link``'s <link>: its visuals, the same shapes as collisions, its <inertial>."""
    element = ET.SubElement(robot, "link", name=link.name)
    for kind in ("visual", "collision"):  # the collision shapes are the visuals
        for visual in link.visuals:
            v = ET.SubElement(element, kind)
            ET.SubElement(v, "origin", xyz=_fmt(visual.xyz), rpy=_fmt(visual.rpy))
            geometry = ET.SubElement(v, "geometry")
            if visual.shape == "box":
                ET.SubElement(geometry, "box", size=_fmt(visual.size))
            elif visual.shape == "cylinder":
                radius, length = visual.size
                ET.SubElement(geometry, "cylinder", radius=_fmt((radius,)), length=_fmt((length,)))
            else:
                ET.SubElement(geometry, "sphere", radius=_fmt(visual.size))
            if kind == "visual":
                ET.SubElement(v, "material", name=visual.material)
    if link.mass is not None:
        inertial = ET.SubElement(element, "inertial")
        ET.SubElement(inertial, "origin", xyz=_fmt(link.com), rpy="0 0 0")
        ET.SubElement(inertial, "mass", value=_fmt((link.mass,)))
        ixx, iyy, izz = link.inertia
        ET.SubElement(
            inertial,
            "inertia",
            ixx=_fmt((ixx,)),
            ixy="0",
            ixz="0",
            iyy=_fmt((iyy,)),
            iyz="0",
            izz=_fmt((izz,)),
        )


def _add_joint(robot: ET.Element, joint: JointSpec, params: RobotParams) -> None:
    """``joint``'s <joint>: origin, axis and limits; an active joint's friction in <dynamics>."""
    element = ET.SubElement(robot, "joint", name=joint.name, type=joint.kind)
    ET.SubElement(element, "parent", link=joint.parent)
    ET.SubElement(element, "child", link=joint.child)
    ET.SubElement(element, "origin", xyz=_fmt(joint.xyz), rpy=_fmt(joint.rpy))
    if joint.kind == "fixed":
        return
    ET.SubElement(element, "axis", xyz=_fmt(joint.axis))
    ET.SubElement(
        element,
        "limit",
        lower=_fmt((joint.lower,)),
        upper=_fmt((joint.upper,)),
        effort=_fmt((joint.effort,)),
        velocity=_fmt((_VELOCITY_LIMIT_RAD_S,)),
    )
    if joint.name in JOINTS:
        ET.SubElement(
            element,
            "dynamics",
            damping=_fmt((params.viscous_friction_nms_per_rad,)),
            friction=_fmt((params.coulomb_friction_nm,)),
        )


def _add_transmissions(robot: ET.Element, params: RobotParams) -> None:
    """One <transmission> per active joint: its motor and the gear ratio."""
    for i, joint in enumerate(JOINTS, start=1):
        transmission = ET.SubElement(robot, "transmission", name=f"{joint}_transmission")
        ET.SubElement(transmission, "type").text = "transmission_interface/SimpleTransmission"
        tj = ET.SubElement(transmission, "joint", name=joint)
        ET.SubElement(tj, "hardwareInterface").text = "hardware_interface/EffortJointInterface"
        actuator = ET.SubElement(transmission, "actuator", name=f"motor{i}")
        ET.SubElement(actuator, "mechanicalReduction").text = _fmt((params.gear_ratio,))
