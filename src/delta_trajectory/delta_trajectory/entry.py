"""Console entry points (delta_ros.entry: a Ctrl-C during the imports is a clean exit 0)."""

from delta_ros.entry import entry

trajectory = entry("delta_trajectory.trajectory_node")
