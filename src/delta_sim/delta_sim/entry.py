"""Console entry points (delta_ros.entry: a Ctrl-C during the imports is a clean exit 0)."""

from delta_ros.entry import entry

plant = entry("delta_sim.plant_node")
