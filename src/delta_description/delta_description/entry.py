"""Console entry points (delta_ros.entry: a Ctrl-C during the imports is a clean exit 0)."""

from delta_ros.entry import entry

live_view = entry("delta_description.live_node")
