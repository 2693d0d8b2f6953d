"""Exceptions of the bag package (rosbag2-compatible MCAP bags).

Every error derives from :class:`BagError`, itself a :class:`delta_sim.errors.DeltaSimError`.
Messages name the offending path, topic, type or field.
"""

from __future__ import annotations

from delta_sim.errors import DeltaSimError

__all__ = ["BagError", "BagExistsError", "BagFormatError", "QosError", "DefinitionNotFoundError"]


class BagError(DeltaSimError):
    """Base class of every error raised by delta_sim.bag."""


class BagExistsError(BagError, FileExistsError):
    """The output bag directory already exists (a bag is never overwritten)."""


class BagFormatError(BagError, ValueError):
    """A bag, an MCAP file or a metadata.yaml is missing, malformed or of an unsupported form."""


class QosError(BagError, ValueError):
    """A QoS profile field is missing or outside its accepted values."""


class DefinitionNotFoundError(BagError, LookupError):
    """No installed .msg definition (or type hash) was found for a message type."""
