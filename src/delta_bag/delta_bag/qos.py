"""QoS profiles in the form rosbag2 (metadata version 9) stores them.

A bag records, per topic, the QoS profiles its publishers offered (``offered_qos_profiles``):
in metadata.yaml as a YAML sequence of maps, and in each MCAP channel's metadata as the same
sequence dumped to a string. Version 9 writes the policies as strings (rmw's names) and the
durations as ``{sec, nsec}``::

    - history: keep_last          # system_default | keep_last | keep_all | unknown
      depth: 10
      reliability: reliable       # system_default | reliable | best_effort | unknown
                                  #   | best_available
      durability: volatile        # system_default | transient_local | volatile | unknown
                                  #   | best_available
      deadline: {sec: 9223372036, nsec: 854775807}     # "infinite" = RMW_DURATION_INFINITE
      lifespan: {sec: 9223372036, nsec: 854775807}
      liveliness: automatic       # system_default | automatic | manual_by_topic | unknown
                                  #   | best_available
      liveliness_lease_duration: {sec: 9223372036, nsec: 854775807}
      avoid_ros_namespace_conventions: false

Older versions (4-8) stored the policies as the rmw enum integers; ``QosProfile.from_dict``
reads both. Durations are held here as integer nanoseconds: infinite is 2**63 - 1 ns, which
splits into exactly sec 9223372036, nsec 854775807 (source: rosbag2_storage qos.cpp and rmw).

``adapt_request_to_offers`` is rosbag2's rule for the recorder's subscription: reliable only if
every publisher offers reliable, transient_local only if every publisher offers it.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from delta_bag import _yamlcpp
from delta_bag.errors import QosError

__all__ = [
    "INFINITE_NS",
    "HISTORY",
    "RELIABILITY",
    "DURABILITY",
    "LIVELINESS",
    "QosProfile",
    "duration_to_dict",
    "duration_from_dict",
    "dump_qos_profiles",
    "parse_qos_profiles",
    "adapt_request_to_offers",
]

INFINITE_NS = 2**63 - 1
"""RMW_DURATION_INFINITE in nanoseconds ({sec: 9223372036, nsec: 854775807})."""

# Accepted names, and the rmw enum values that metadata versions <= 8 wrote instead.
HISTORY = {"system_default": 0, "keep_last": 1, "keep_all": 2, "unknown": 3}
RELIABILITY = {
    "system_default": 0,
    "reliable": 1,
    "best_effort": 2,
    "unknown": 3,
    "best_available": 4,
}
DURABILITY = {
    "system_default": 0,
    "transient_local": 1,
    "volatile": 2,
    "unknown": 3,
    "best_available": 4,
}
LIVELINESS = {
    "system_default": 0,
    "automatic": 1,
    "manual_by_node": 2,
    "manual_by_topic": 3,
    "unknown": 4,
    "best_available": 5,
}

# Durations that Foxy-era RMWs reported for "infinite"; rosbag2 maps them to INFINITE_NS.
_FOXY_INFINITE = {
    (0x7FFFFFFF, 0xFFFFFFFF),
    (0x7FFFFFFF, 0x7FFFFFFF),
    (INFINITE_NS // 10**9, INFINITE_NS % 10**9),
}


def duration_to_dict(nanoseconds: int) -> dict[str, int]:
    """``{sec, nsec}`` of a duration in ns (infinite -> {sec: 9223372036, nsec: 854775807})."""
    return {"sec": nanoseconds // 10**9, "nsec": nanoseconds % 10**9}


def duration_from_dict(value: Mapping[str, Any], field: str = "duration") -> int:
    """Nanoseconds of a ``{sec, nsec}`` map; the Foxy "infinite" forms map to INFINITE_NS."""
    try:
        sec, nsec = int(value["sec"]), int(value["nsec"])
    except (KeyError, TypeError, ValueError):
        raise QosError(f"QoS field '{field}' must be a map {{sec, nsec}}, got {value!r}") from None
    if sec < 0 or nsec < 0:
        raise QosError(f"QoS field '{field}' must be non-negative, got {value!r}")
    if (sec, nsec) in _FOXY_INFINITE:
        return INFINITE_NS
    return min(sec * 10**9 + nsec, INFINITE_NS)


def _policy(value: Any, names: Mapping[str, int], field: str) -> str:
    if isinstance(value, bool):
        raise QosError(f"QoS field '{field}' must be one of {sorted(names)}, got {value!r}")
    if isinstance(value, int):
        for name, number in names.items():
            if number == value:
                return name
        raise QosError(
            f"QoS field '{field}' = {value} is not an rmw enum value {sorted(names.values())}"
        )
    if isinstance(value, str) and value in names:
        return value
    raise QosError(f"QoS field '{field}' must be one of {sorted(names)}, got {value!r}")


@dataclass(frozen=True)
class QosProfile:
    """One offered (or requested) QoS profile, as rosbag2 records it."""

    history: str = "keep_last"  # one of HISTORY
    depth: int = 10  # history depth [messages], 0 .. 2**32-1 (0 = unknown)
    reliability: str = "reliable"  # one of RELIABILITY
    durability: str = "volatile"  # one of DURABILITY
    deadline_ns: int = INFINITE_NS  # [ns], 0 .. INFINITE_NS
    lifespan_ns: int = INFINITE_NS  # [ns], 0 .. INFINITE_NS
    liveliness: str = "automatic"  # one of LIVELINESS
    liveliness_lease_duration_ns: int = INFINITE_NS  # [ns], 0 .. INFINITE_NS
    avoid_ros_namespace_conventions: bool = False

    def __post_init__(self) -> None:
        for field, names in (
            ("history", HISTORY),
            ("reliability", RELIABILITY),
            ("durability", DURABILITY),
            ("liveliness", LIVELINESS),
        ):
            value = getattr(self, field)
            if not isinstance(value, str) or value not in names:
                raise QosError(f"QoS field '{field}' must be one of {sorted(names)}, got {value!r}")
        if (
            isinstance(self.depth, bool)
            or not isinstance(self.depth, int)
            or not 0 <= self.depth <= 2**32 - 1
        ):
            raise QosError(
                f"QoS field 'depth' must be an integer in [0, 2**32-1], got {self.depth!r}"
            )
        for field in ("deadline_ns", "lifespan_ns", "liveliness_lease_duration_ns"):
            value = getattr(self, field)
            if (
                isinstance(value, bool)
                or not isinstance(value, int)
                or not 0 <= value <= INFINITE_NS
            ):
                raise QosError(
                    f"QoS field '{field}' must be an integer in [0, 2**63-1] ns, got {value!r}"
                )
        if not isinstance(self.avoid_ros_namespace_conventions, bool):
            raise QosError(
                "QoS field 'avoid_ros_namespace_conventions' must be a bool, got "
                f"{self.avoid_ros_namespace_conventions!r}"
            )

    def to_dict(self) -> dict[str, Any]:
        """The version-9 map, keys in rosbag2's order (qos.cpp ``encode``)."""
        return {
            "history": self.history,
            "depth": self.depth,
            "reliability": self.reliability,
            "durability": self.durability,
            "deadline": duration_to_dict(self.deadline_ns),
            "lifespan": duration_to_dict(self.lifespan_ns),
            "liveliness": self.liveliness,
            "liveliness_lease_duration": duration_to_dict(self.liveliness_lease_duration_ns),
            "avoid_ros_namespace_conventions": self.avoid_ros_namespace_conventions,
        }

    @classmethod
    def from_dict(cls, value: Mapping[str, Any]) -> QosProfile:
        """Read a version-9 map (string policies) or an older one (rmw enum integers)."""
        if not isinstance(value, Mapping):
            raise QosError(f"a QoS profile must be a map, got {value!r}")
        known = {
            "history",
            "depth",
            "reliability",
            "durability",
            "deadline",
            "lifespan",
            "liveliness",
            "liveliness_lease_duration",
            "avoid_ros_namespace_conventions",
        }
        missing = sorted(known - set(value))
        if missing:
            raise QosError(f"QoS profile lacks field(s) {missing}")
        avoid = value["avoid_ros_namespace_conventions"]
        if isinstance(avoid, str) and avoid in ("true", "false"):
            avoid = avoid == "true"
        depth = value["depth"]
        try:
            depth = int(depth) if not isinstance(depth, bool) else depth
        except (TypeError, ValueError):
            raise QosError(f"QoS field 'depth' must be an integer, got {depth!r}") from None
        return cls(
            history=_policy(value["history"], HISTORY, "history"),
            depth=depth,
            reliability=_policy(value["reliability"], RELIABILITY, "reliability"),
            durability=_policy(value["durability"], DURABILITY, "durability"),
            deadline_ns=duration_from_dict(value["deadline"], "deadline"),
            lifespan_ns=duration_from_dict(value["lifespan"], "lifespan"),
            liveliness=_policy(value["liveliness"], LIVELINESS, "liveliness"),
            liveliness_lease_duration_ns=duration_from_dict(
                value["liveliness_lease_duration"], "liveliness_lease_duration"
            ),
            avoid_ros_namespace_conventions=avoid,
        )


def dump_qos_profiles(profiles: Iterable[QosProfile]) -> str:
    """The string rosbag2 stores in an MCAP channel's ``offered_qos_profiles`` metadata.

    It is ``YAML::Dump`` of the version-9 sequence (``[]`` when no publisher was known).
    """
    return _yamlcpp.dump([profile.to_dict() for profile in profiles])


def parse_qos_profiles(value: str | Sequence[Mapping[str, Any]] | None) -> list[QosProfile]:
    """Profiles from a channel-metadata string, a metadata.yaml sequence, or ``""``/None."""
    if value is None or value == "":
        return []
    if isinstance(value, str):
        import yaml

        try:
            value = yaml.safe_load(value)
        except yaml.YAMLError as error:
            raise QosError(f"offered_qos_profiles is not YAML: {error}") from None
        if value is None:
            return []
    if not isinstance(value, (list, tuple)):
        raise QosError(f"offered_qos_profiles must be a sequence of maps, got {value!r}")
    return [QosProfile.from_dict(item) for item in value]


def adapt_request_to_offers(offers: Sequence[QosProfile]) -> tuple[str, str]:
    """(reliability, durability) a recorder should request to match every offer.

    rosbag2's rule (qos.cpp ``adapt_request_to_offers``): reliable if all publishers offer
    reliable, else best_effort (which matches both); transient_local if all offer it, else
    volatile. With no offer at all: (reliable, volatile), rosbag2's default request.
    """
    if not offers:
        return "reliable", "volatile"
    reliability = "reliable" if all(o.reliability == "reliable" for o in offers) else "best_effort"
    durability = (
        "transient_local" if all(o.durability == "transient_local" for o in offers) else "volatile"
    )
    return reliability, durability
