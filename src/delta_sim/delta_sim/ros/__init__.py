"""ROS 2 adapter helpers shared by the delta_sim and delta_trajectory nodes (these import rclpy)."""
