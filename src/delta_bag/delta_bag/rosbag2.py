"""rosbag2_py's API (ROS 2 Jazzy): the real rosbag2_py when it imports, else delta_bag's.

Code that writes or reads bags through rosbag2_py's classes imports them from here::

    from delta_bag.rosbag2 import (
        ConverterOptions, SequentialReader, SequentialWriter, StorageOptions, TopicMetadata)

and runs unchanged in both set-ups: with a sourced ROS 2 Jazzy (``import rosbag2_py``
succeeds) these names are rosbag2_py's own classes; without one (the embedded set-up: ROS 2
from its Python wheels, which bring no rosbag2) they are :mod:`delta_bag.sequential`'s, built on
:class:`delta_bag.BagWriter` and :func:`delta_bag.open_bag`. :data:`BACKEND` says which:
``"rosbag2_py"`` or ``"delta_bag"``. The environment variable ``DELTA_BAG_BACKEND`` set to one of
these names forces it (``rosbag2_py`` then fails if it does not import); empty or ``auto``
chooses as above. The choice is made at the first use of a name below, once per process:
importing this module imports neither rosbag2_py nor rclpy.

Exported by name: ``StorageOptions``, ``ConverterOptions``, ``StorageFilter``,
``TopicMetadata``, ``MessageDefinition``, ``SequentialWriter``, ``SequentialReader``,
``get_default_storage_id``, ``get_registered_readers``, ``get_registered_writers``; the subset
of rosbag2_py that :mod:`delta_bag.sequential` implements, with Jazzy's signatures.

Where the two differ in kind, these functions take either backend's objects:

- :func:`qos_profiles`: ``TopicMetadata.offered_qos_profiles`` in the backend's own form,
  from :class:`delta_bag.QosProfile` (rosbag2_py holds rclcpp ``QoS`` wrappers);
- :func:`offered_qos`: a TopicMetadata's offers as :class:`delta_bag.QosProfile`.

The bag's ``custom_data`` (where the run record travels, :mod:`delta_bag.run_record`) is
``StorageOptions.custom_data`` when writing and ``get_metadata().custom_data`` when reading, in
both. What rosbag2_py has no form for (integrity verification and salvage, the crash-loss bound
of a chunk, custom_data added after open) is on :mod:`delta_bag.sequential`'s classes only.
"""

from __future__ import annotations

import functools
import importlib
import os
from collections.abc import Callable, Iterable, Mapping
from types import ModuleType
from typing import TYPE_CHECKING, Any

from delta_bag.errors import BagError
from delta_bag.qos import HISTORY, QosProfile, dump_qos_profiles

if TYPE_CHECKING:  # the names resolved lazily below
    from delta_bag.sequential import (
        ConverterOptions,
        MessageDefinition,
        SequentialReader,
        SequentialWriter,
        StorageFilter,
        StorageOptions,
        TopicMetadata,
        get_default_storage_id,
        get_registered_readers,
        get_registered_writers,
    )

    BACKEND: str

__all__ = [
    "BACKEND",
    "BACKENDS",
    "BACKEND_ENV",
    "API",
    "choose_backend",
    "backend",
    "implementation",
    "qos_profiles",
    "offered_qos",
    "ConverterOptions",
    "MessageDefinition",
    "SequentialReader",
    "SequentialWriter",
    "StorageFilter",
    "StorageOptions",
    "TopicMetadata",
    "get_default_storage_id",
    "get_registered_readers",
    "get_registered_writers",
]

REAL = "rosbag2_py"
EMBEDDED = "delta_bag"
BACKENDS = (REAL, EMBEDDED)
BACKEND_ENV = "DELTA_BAG_BACKEND"
"""Environment variable that forces the backend: ``rosbag2_py``, ``delta_bag``, or ``auto``."""
API = (
    "ConverterOptions",
    "MessageDefinition",
    "SequentialReader",
    "SequentialWriter",
    "StorageFilter",
    "StorageOptions",
    "TopicMetadata",
    "get_default_storage_id",
    "get_registered_readers",
    "get_registered_writers",
)
"""The names exported from the chosen backend."""
QOS_METADATA_VERSION = 9


def choose_backend(
    environ: Mapping[str, str] | None = None,
    importer: Callable[[str], ModuleType] = importlib.import_module,
) -> str:
    """``"rosbag2_py"`` if ``DELTA_BAG_BACKEND`` says so or (unset, empty, ``auto``)
    ``importer("rosbag2_py")`` succeeds, else ``"delta_bag"``.

    Raises
    ------
    BagError
        ``DELTA_BAG_BACKEND`` names no backend, or names rosbag2_py and it does not import.
    """
    wanted = (os.environ if environ is None else environ).get(BACKEND_ENV, "").strip()
    if wanted not in ("", "auto", *BACKENDS):
        raise BagError(f"{BACKEND_ENV}={wanted!r}: expected one of {[*BACKENDS, 'auto']}")
    if wanted == EMBEDDED:
        return EMBEDDED
    try:
        importer(REAL)
    except ImportError as error:
        if wanted == REAL:
            raise BagError(
                f"{BACKEND_ENV}={REAL} but rosbag2_py does not import: {error}"
            ) from None
        return EMBEDDED
    return REAL


@functools.cache
def backend() -> str:
    """The backend of this process (:func:`choose_backend`, decided once)."""
    return choose_backend()


def implementation() -> ModuleType:
    """The module the exported names come from: ``rosbag2_py`` or ``delta_bag.sequential``."""
    return importlib.import_module(REAL if backend() == REAL else "delta_bag.sequential")


def __getattr__(name: str) -> Any:
    if name == "BACKEND":
        return backend()
    if name in API:
        return getattr(implementation(), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


def qos_profiles(offers: Iterable[QosProfile | Mapping[str, Any]]) -> list[Any]:
    """``offered_qos_profiles`` for the backend's ``TopicMetadata``, from
    :class:`delta_bag.QosProfile` objects or version-9 QoS maps."""
    profiles = [p if isinstance(p, QosProfile) else QosProfile.from_dict(p) for p in offers]
    if backend() != REAL or not profiles:
        return profiles
    real = implementation()
    return list(real.to_rclcpp_qos_vector(dump_qos_profiles(profiles), QOS_METADATA_VERSION))


def offered_qos(topic_metadata: Any) -> tuple[QosProfile, ...]:
    """A TopicMetadata's ``offered_qos_profiles`` (either backend's) as QosProfile objects."""
    out = []
    for profile in topic_metadata.offered_qos_profiles:
        if isinstance(profile, QosProfile):
            out.append(profile)
        elif isinstance(profile, Mapping):
            out.append(QosProfile.from_dict(profile))
        else:  # rosbag2_py's rclcpp QoS wrapper: read through rclpy's QoSProfile
            out.append(_from_rclpy(implementation().convert_rclcpp_qos_to_rclpy_qos(profile)))
    return tuple(out)


def _from_rclpy(qos: Any) -> QosProfile:
    """A QosProfile from an rclpy ``QoSProfile`` (policies as rmw enum values)."""

    def span(duration: Any) -> dict[str, int]:
        sec, nsec = divmod(int(duration.nanoseconds), 10**9)
        return {"sec": sec, "nsec": nsec}

    history = int(qos.history)
    return QosProfile.from_dict(
        {
            "history": history if history in HISTORY.values() else HISTORY["unknown"],
            "depth": int(qos.depth),
            "reliability": int(qos.reliability),
            "durability": int(qos.durability),
            "deadline": span(qos.deadline),
            "lifespan": span(qos.lifespan),
            "liveliness": int(qos.liveliness),
            "liveliness_lease_duration": span(qos.liveliness_lease_duration),
            "avoid_ros_namespace_conventions": bool(qos.avoid_ros_namespace_conventions),
        }
    )
