"""The recorder node's ROS pieces beside the node (rclpy; delta_bag's core modules use none)."""
