"""The robot's joint names, in chain order (chains at 0, 120, 240 deg): a module that loads
nothing, for nodes that need the names but not the model (the trajectory node)."""

JOINTS = ("joint1", "joint2", "joint3")
