"""The robot's joint names, in chain order (chains at 0, 120, 240 deg): a module that loads
nothing, for nodes that need the names but not the model (the trajectory node). The names
are the controller interface's, :data:`delta_protocol.names.JOINTS`."""

from delta_protocol.names import JOINTS

__all__ = ["JOINTS"]
