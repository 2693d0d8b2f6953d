"""The robot itself drawn along its path (file ``robot.png``): a 3-D view, a front view (x-z)
and the platform path from above (x-y, zoomed to the path).

The links are those of the robot description (delta_sim.description, the generator of the URDF
the plant publishes on /robot_description): base plate and motors, upper arms from each joint
axis to its elbow, forearms from the elbow to the platform joint, the platform, at a few
measured poses along the run (the passive joints from the kinematics, as /tf has them; the
latest pose drawn solid, earlier ones faded), with the reference path (black, dashed) and the
actual platform path of each run. Drawn on ``matplotlib.figure.Figure`` (no pyplot state).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from delta_sim.description import DeltaDescription
from delta_sim.errors import DeltaSimError
from delta_sim.params import RobotParams

__all__ = ["robot_figure", "robot_segments"]

ARM_COLOUR = "#f28c1a"
FOREARM_COLOUR = "#3a8ee6"
PLATFORM_COLOUR = "#27b35a"
BASE_COLOUR = "#8c9196"
PATH_COLOURS = ("C0", "C3", "C2", "C4", "C1")


def robot_segments(description: DeltaDescription, theta: np.ndarray) -> dict[str, np.ndarray]:
    """Points of the drawn links at joint angles ``theta`` [rad], in the base frame [m].

    Returns ``{"axes": (3, 3) joint-axis points, "elbows": (3, 3), "balls": (3, 3) platform
    joints, "platform": (3,) centre}``, each link's ends taken from its frame in the description
    (origin and origin + length along its x axis).
    """
    poses = description.link_poses(theta)
    P = description.params
    axes, elbows, balls = [], [], []
    for i in (1, 2, 3):
        r_arm, o_arm = poses[f"upper_arm{i}"]
        r_fore, o_fore = poses[f"forearm{i}"]
        axes.append(o_arm)
        elbows.append(o_arm + P.upper_arm_length_m * r_arm[:, 0])
        balls.append(o_fore + P.forearm_length_m * r_fore[:, 0])
    return {
        "axes": np.array(axes),
        "elbows": np.array(elbows),
        "balls": np.array(balls),
        "platform": poses["platform"][1],
    }


def _pose_indices(t: np.ndarray, count: int) -> list[int]:
    """``count`` samples spread over the run, the last one included."""
    n = len(t)
    return sorted({int(round(k)) for k in np.linspace(0.15 * (n - 1), n - 1, count)})


def _draw_robot(ax3, ax2, seg: dict[str, np.ndarray], alpha: float, robot: RobotParams) -> None:
    mm = 1e3
    axes, elbows, balls = seg["axes"] * mm, seg["elbows"] * mm, seg["balls"] * mm
    lw = 1.0 if alpha < 1 else 1.6
    for i in range(3):
        arm = np.stack([axes[i], elbows[i]])
        fore = np.stack([elbows[i], balls[i]])
        ax3.plot(*arm.T, color=ARM_COLOUR, lw=5 * lw, alpha=alpha, solid_capstyle="round")
        ax3.plot(*fore.T, color=FOREARM_COLOUR, lw=2 * lw, alpha=alpha)
        ax2.plot(arm[:, 0], arm[:, 2], color=ARM_COLOUR, lw=5 * lw, alpha=alpha)
        ax2.plot(fore[:, 0], fore[:, 2], color=FOREARM_COLOUR, lw=2 * lw, alpha=alpha)
        ax3.scatter(*elbows[i], color=ARM_COLOUR, s=18, alpha=alpha, depthshade=False)
    triangle = Poly3DCollection([balls], facecolor=PLATFORM_COLOUR, edgecolor="k", alpha=alpha)
    triangle.set_linewidth(0.6)
    ax3.add_collection3d(triangle)
    ax2.fill(balls[:, 0], balls[:, 2], color=PLATFORM_COLOUR, alpha=alpha, ec="k", lw=0.6)


def _draw_base(ax3, ax2, seg: dict[str, np.ndarray], robot: RobotParams) -> None:
    mm = 1e3
    radius = (robot.base_radius_m + 0.08) * mm
    phi = np.linspace(0, 2 * np.pi, 61)
    plate = np.stack([radius * np.cos(phi), radius * np.sin(phi), np.full_like(phi, 70.0)], 1)
    ax3.add_collection3d(
        Poly3DCollection([plate], facecolor=BASE_COLOUR, edgecolor="0.3", alpha=0.35)
    )
    ax2.fill_between([-radius, radius], 55.0, 85.0, color=BASE_COLOUR, alpha=0.5, lw=0)
    axes = seg["axes"] * mm
    ax3.scatter(*axes.T, color="0.15", s=60, marker="s", depthshade=False, label="motors")
    ax2.scatter(axes[:, 0], axes[:, 2], color="0.15", s=60, marker="s", label="motors")


def robot_figure(
    robot: RobotParams,
    t: np.ndarray,
    q: np.ndarray,
    paths: Sequence[tuple[str, np.ndarray]],
    p_ref: np.ndarray,
    path: Path,
    poses: int = 4,
    title: str = "The Delta robot along its path",
) -> Path:
    """Write ``robot.png``.

    Parameters
    ----------
    robot : RobotParams
        The robot drawn (the run's true robot).
    t : ndarray, shape (n,)
        Sample times [s] of ``q``.
    q : ndarray, shape (n, 3)
        Measured joint angles [rad] of the run whose robot is drawn.
    paths : sequence of (label, ndarray (n_i, 3))
        Actual platform paths [m] to overlay, one per run.
    p_ref : ndarray, shape (m, 3)
        Reference platform path [m].
    path : Path
        Output file.
    poses : int
        How many poses along the run to draw.
    """
    description = DeltaDescription(robot)
    fig = Figure(figsize=(14.5, 7.6))
    grid = fig.add_gridspec(1, 3, width_ratios=(1.25, 1.0, 0.8))
    ax3 = fig.add_subplot(grid[0, 0], projection="3d")
    ax2 = fig.add_subplot(grid[0, 1])
    axp = fig.add_subplot(grid[0, 2])
    segs = []
    shown_t = []
    for k in _pose_indices(np.asarray(t), poses):
        if not np.all(np.isfinite(q[k])):
            continue
        try:
            segs.append(robot_segments(description, q[k]))
            shown_t.append(float(t[k]))
        except DeltaSimError:
            continue
    if segs:
        _draw_base(ax3, ax2, segs[-1], robot)
    for j, seg in enumerate(segs):
        _draw_robot(ax3, ax2, seg, 1.0 if j == len(segs) - 1 else 0.28, robot)
    mm = 1e3
    ref = np.asarray(p_ref) * mm
    for i, (label, p) in enumerate(paths):  # widest first, so that every run shows
        p = np.asarray(p) * mm
        colour = PATH_COLOURS[i % len(PATH_COLOURS)]
        width = 2.6 - 1.6 * i / max(1, len(paths) - 1) if len(paths) > 1 else 1.4
        for ax, (a, b) in ((ax2, (0, 2)), (axp, (0, 1))):
            ax.plot(p[:, a], p[:, b], color=colour, lw=width, label=f"actual path ({label})")
        ax3.plot(*p.T, color=colour, lw=width, label=f"actual path ({label})")
    ax3.plot(*ref.T, color="k", ls="--", lw=1.0, label="reference path")
    for ax, (a, b) in ((ax2, (0, 2)), (axp, (0, 1))):
        ax.plot(ref[:, a], ref[:, b], color="k", ls="--", lw=1.0, label="reference path")
    centres = np.array([seg["platform"] for seg in segs]) * mm if segs else np.zeros((0, 3))
    axp.scatter(
        centres[:, 0],
        centres[:, 1],
        color=PLATFORM_COLOUR,
        s=45,
        ec="k",
        zorder=5,
        label="platform at the drawn poses",
    )
    axp.set_aspect("equal", adjustable="datalim")
    axp.set_xlabel("x [mm]")
    axp.set_ylabel("y [mm]")
    axp.set_title("the path from above (x-y, zoomed)")
    axp.grid(True, alpha=0.3)
    axp.legend(loc="upper right", fontsize=8, framealpha=0.85)
    # the links' colours in the legend: handles of their own, not empty series on the axes
    link_keys = [
        Line2D([], [], color=colour, lw=width, label=name)
        for colour, name, width in (
            (ARM_COLOUR, "upper arms", 5),
            (FOREARM_COLOUR, "forearms", 2),
            (PLATFORM_COLOUR, "platform", 6),
        )
    ]
    reach = (robot.base_radius_m + robot.upper_arm_length_m + 0.05) * mm
    low = min(float(np.nanmin(ref[:, 2])) if ref.size else -1000.0, -900.0) - 80.0
    ax3.set_xlim(-reach, reach)
    ax3.set_ylim(-reach, reach)
    ax3.set_zlim(low, 120.0)
    ax3.set_box_aspect((2 * reach, 2 * reach, 120.0 - low))
    ax3.view_init(elev=18, azim=-58)
    ax3.set_xlabel("x [mm]")
    ax3.set_ylabel("y [mm]")
    ax3.set_zlabel("z [mm]")
    ax3.set_title("3-D view")
    ax2.set_xlim(-reach, reach)
    ax2.set_ylim(low, 120.0)
    ax2.set_aspect("equal")
    ax2.set_xlabel("x [mm]")
    ax2.set_ylabel("z [mm]")
    ax2.set_title("front view (x-z)")
    ax2.grid(True, alpha=0.3)
    handles, _ = ax2.get_legend_handles_labels()
    ax2.legend(handles=handles + link_keys, loc="lower right", fontsize=8, framealpha=0.85)
    times = ", ".join(f"{s:.2f}" for s in shown_t)
    fig.suptitle(f"{title}: poses at t = {times} s (latest solid)")
    fig.subplots_adjust(left=0.01, right=0.99, top=0.9, bottom=0.08, wspace=0.36)
    fig.savefig(path, dpi=110)
    return path
