"""Console entry points (delta_ros.entry: a Ctrl-C during the imports is a clean exit 0)."""

from delta_ros.entry import entry

controller = entry("delta_ladrc.controller_node")
controllers = entry("delta_ladrc.controller_node", "main_composed")
