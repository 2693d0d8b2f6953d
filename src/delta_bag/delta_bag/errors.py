"""Exceptions of the bag package (rosbag2-compatible MCAP bags).

Every error derives from :class:`BagError`.
Messages name the offending path, topic, type or field.
"""

from __future__ import annotations

__all__ = ["BagError", "BagExistsError", "BagFormatError", "QosError", "DefinitionNotFoundError"]


class BagError(Exception):
    """Base class of every error raised by delta_bag."""


class BagExistsError(BagError, FileExistsError):
    """The output bag directory already exists (a bag is never overwritten)."""


class BagFormatError(BagError, ValueError):
    """A bag, an MCAP file or a metadata.yaml is missing, malformed or of an unsupported form."""


class QosError(BagError, ValueError):
    """A QoS profile field is missing or outside its accepted values."""


class DefinitionNotFoundError(BagError, LookupError):
    """No installed .msg definition (or type hash) was found for a message type."""
