"""Console entry points (delta_ros.entry: a Ctrl-C during the imports is a clean exit 0)."""

from delta_ros.entry import entry

record = entry("delta_bag.recorder_node")
replay = entry("delta_bag.replay_node")
