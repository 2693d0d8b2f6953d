"""Exceptions of the bag package (rosbag2-compatible MCAP bags).

Every error derives from :class:`BagError`.
Messages name the offending path, topic, type or field.
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "BagError",
    "BagExistsError",
    "BagFormatError",
    "BagUnsupportedError",
    "BagIntegrityError",
    "QosError",
    "DefinitionNotFoundError",
]


class BagError(Exception):
    """Base class of every error raised by delta_bag."""


class BagExistsError(BagError, FileExistsError):
    """The output bag directory already exists (a bag is never overwritten)."""


class BagFormatError(BagError, ValueError):
    """A bag, an MCAP file or a metadata.yaml is missing, malformed or of an unsupported form."""


class BagUnsupportedError(BagFormatError):
    """The bag is stored in a form this reader does not read (storage, compression)."""


class BagIntegrityError(BagFormatError):
    """The bag is damaged or short; ``integrity`` (a :class:`delta_bag.integrity.BagIntegrity`)
    says exactly what is unreadable or missing. Reading with ``salvage=True`` reads the rest."""

    def __init__(self, message: str, integrity: Any = None) -> None:
        super().__init__(message)
        self.integrity = integrity


class QosError(BagError, ValueError):
    """A QoS profile field is missing or outside its accepted values."""


class DefinitionNotFoundError(BagError, LookupError):
    """No installed .msg definition (or type hash) was found for a message type."""
