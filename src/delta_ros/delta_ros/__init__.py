"""delta_ros: the one ROS 2 adapter layer every node of the project uses.

- :mod:`delta_ros.param_spec`: a parameter's schema (pure data, no rclpy), shared by the cores'
  parameter tables, the nodes and the composition layer.
- :mod:`delta_ros.params`: declaring those tables on a node, with descriptors and refusals.
- :mod:`delta_ros.qos`: the QoS profiles of the project's topics.
- :mod:`delta_ros.lean_spin`, :mod:`delta_ros.run`: the spin loop, stop and signal handling and
  the Jazzy node ``main()`` skeleton.
- :mod:`delta_ros.stamps`: header stamps to and from integer nanoseconds.

Private rclpy API, where the project needs it (a reusable wait set), is confined to this package.
"""
