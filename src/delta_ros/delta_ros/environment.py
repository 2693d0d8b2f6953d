"""The project's environment variables: every one is read here, and only here (the edge).

How a run executes is not among them: that is ``delta_ros.execution.ExecutionOptions``, passed
down as arguments. What stays in the environment is what a process inherits from where it runs:

======================  ==================================================================
variable                meaning
======================  ==================================================================
DELTA_CONFIG_DIR        the configuration directory (robot.yaml, scenarios/, ...), in place
                        of the repository's or the installed one (delta_bringup.scenario)
DELTA_ROBOT_YAML        the robot file (delta_sim.params), in place of config/robot.yaml
DELTA_TRAJECTORIES_YAML the trajectories file (delta_trajectory.config)
DELTA_NODE_DEFAULTS     the nodes' installed defaults (delta_ros.node_defaults), in place of
                        config/node_defaults.yaml
DELTA_SCRATCH_DIR       where a fetched run writes on a Dask worker's host (default: the
                        system's temporary directory; delta_studies.engine)
DELTA_PARENT_PID        set by delta_bringup.processes for each node it starts: the node stops
                        once that process is gone (delta_ros.run.watch_parent)
DELTA_LINK              set by delta_bringup.netns for a node across an emulated link: its
                        description, which the plant adds to its start-up line
DELTA_EVALUATE_CACHE    where scripts/evaluate keeps the baselines' results (default
                        $XDG_CACHE_HOME/delta_ladrc/evaluate; delta_studies.evaluate)
XDG_CACHE_HOME          the user's cache directory (default ~/.cache)
======================  ==================================================================

(``DELTA_VENV`` is read by the shell scripts alone: scripts/env.sh, scripts/setup.)
"""

from __future__ import annotations

import os
from collections.abc import Mapping

CONFIG_DIR = "DELTA_CONFIG_DIR"
ROBOT_YAML = "DELTA_ROBOT_YAML"
TRAJECTORIES_YAML = "DELTA_TRAJECTORIES_YAML"
NODE_DEFAULTS = "DELTA_NODE_DEFAULTS"
SCRATCH_DIR = "DELTA_SCRATCH_DIR"
PARENT_PID = "DELTA_PARENT_PID"
LINK = "DELTA_LINK"
EVALUATE_CACHE = "DELTA_EVALUATE_CACHE"
XDG_CACHE_HOME = "XDG_CACHE_HOME"

VARIABLES = (
    CONFIG_DIR,
    ROBOT_YAML,
    TRAJECTORIES_YAML,
    NODE_DEFAULTS,
    SCRATCH_DIR,
    PARENT_PID,
    LINK,
    EVALUATE_CACHE,
    XDG_CACHE_HOME,
)


def _get(name: str, env: Mapping[str, str] | None = None) -> str | None:
    if name not in VARIABLES:
        raise KeyError(f"{name} is not one of the project's environment variables {VARIABLES}")
    value = (os.environ if env is None else env).get(name)
    return value or None


def config_file(variable: str) -> str | None:
    """The path a configuration-file variable (CONFIG_DIR, ROBOT_YAML, TRAJECTORIES_YAML,
    NODE_DEFAULTS) names, or None when unset or empty."""
    return _get(variable)


def scratch_dir() -> str | None:
    """DELTA_SCRATCH_DIR, or None (then the system's temporary directory)."""
    return _get(SCRATCH_DIR)


def parent_pid() -> int | None:
    """The pid DELTA_PARENT_PID names, or None when unset or not an integer."""
    try:
        return int(_get(PARENT_PID) or "")
    except ValueError:
        return None


def link_description() -> str | None:
    """DELTA_LINK: the emulated link this process runs across, or None."""
    return _get(LINK)


def evaluate_cache() -> str | None:
    """DELTA_EVALUATE_CACHE, or None."""
    return _get(EVALUATE_CACHE)


def user_cache_dir() -> str | None:
    """XDG_CACHE_HOME, or None (then ~/.cache)."""
    return _get(XDG_CACHE_HOME)
