"""QoS profiles in rosbag2's version-9 form (delta_bag.qos)."""

from __future__ import annotations

import pytest
import yaml

from delta_bag.errors import QosError
from delta_bag.qos import (
    INFINITE_NS,
    QosProfile,
    adapt_request_to_offers,
    dump_qos_profiles,
    duration_from_dict,
    duration_to_dict,
    parse_qos_profiles,
)

V9_KEYS = [
    "history",
    "depth",
    "reliability",
    "durability",
    "deadline",
    "lifespan",
    "liveliness",
    "liveliness_lease_duration",
    "avoid_ros_namespace_conventions",
]

# What Jazzy's rosbag2 writes for a Fast DDS publisher (history and depth are not reported by
# the graph, so they come out unknown / 0), written out by hand in yaml-cpp's block style.
EXPECTED_DUMP = """\
- history: unknown
  depth: 0
  reliability: reliable
  durability: volatile
  deadline:
    sec: 9223372036
    nsec: 854775807
  lifespan:
    sec: 9223372036
    nsec: 854775807
  liveliness: automatic
  liveliness_lease_duration:
    sec: 9223372036
    nsec: 854775807
  avoid_ros_namespace_conventions: false"""


def test_infinite_is_rmw_duration_infinite():
    # RMW_DURATION_INFINITE = {9223372036 s, 854775807 ns} = INT64_MAX ns
    assert duration_to_dict(INFINITE_NS) == {"sec": 9223372036, "nsec": 854775807}
    assert 9223372036 * 10**9 + 854775807 == 2**63 - 1 == INFINITE_NS
    assert duration_from_dict({"sec": 9223372036, "nsec": 854775807}) == INFINITE_NS


@pytest.mark.parametrize("ns", [0, 1, 999_999_999, 1_000_000_000, 12_345_678_901])
def test_duration_round_trip(ns):
    d = duration_to_dict(ns)
    assert 0 <= d["nsec"] < 10**9
    assert d["sec"] * 10**9 + d["nsec"] == ns
    assert duration_from_dict(d) == ns


@pytest.mark.parametrize("sec,nsec", [(0x7FFFFFFF, 0xFFFFFFFF), (0x7FFFFFFF, 0x7FFFFFFF)])
def test_foxy_infinities_read_as_infinite(sec, nsec):
    assert duration_from_dict({"sec": sec, "nsec": nsec}) == INFINITE_NS


def test_v9_dict_has_rosbag2_keys_in_order_and_string_enums():
    d = QosProfile(
        history="keep_last",
        depth=7,
        reliability="best_effort",
        durability="transient_local",
        deadline_ns=1_500_000_000,
    ).to_dict()
    assert list(d) == V9_KEYS
    assert d["history"] == "keep_last" and d["depth"] == 7
    assert d["reliability"] == "best_effort" and d["durability"] == "transient_local"
    assert d["deadline"] == {"sec": 1, "nsec": 500_000_000}
    assert d["liveliness"] == "automatic" and d["avoid_ros_namespace_conventions"] is False


def test_dump_matches_rosbag2_channel_metadata_text():
    assert dump_qos_profiles([QosProfile(history="unknown", depth=0)]) == EXPECTED_DUMP
    assert dump_qos_profiles([]) == "[]"


def test_dump_parses_back_with_an_independent_yaml_parser():
    profiles = [
        QosProfile(),
        QosProfile(
            history="keep_all",
            depth=0,
            reliability="best_effort",
            lifespan_ns=2_000_000_001,
            liveliness="manual_by_topic",
        ),
    ]
    loaded = yaml.safe_load(dump_qos_profiles(profiles))
    assert loaded == [p.to_dict() for p in profiles]
    assert parse_qos_profiles(dump_qos_profiles(profiles)) == profiles


def test_reads_version_8_integer_enums():
    # A Humble-era (metadata version <= 8) offered_qos_profiles string: rmw enum integers.
    text = (
        "- history: 3\n  depth: 0\n  reliability: 1\n  durability: 2\n  deadline:\n"
        "    sec: 2147483647\n    nsec: 4294967295\n  lifespan:\n    sec: 2147483647\n"
        "    nsec: 4294967295\n  liveliness: 1\n  liveliness_lease_duration:\n"
        "    sec: 2147483647\n    nsec: 4294967295\n  avoid_ros_namespace_conventions: false"
    )
    (profile,) = parse_qos_profiles(text)
    assert profile == QosProfile(
        history="unknown",
        depth=0,
        reliability="reliable",
        durability="volatile",
        liveliness="automatic",
    )


@pytest.mark.parametrize(
    "field,value",
    [
        ("history", "keep_some"),
        ("reliability", "sure"),
        ("durability", 7),
        ("liveliness", None),
        ("depth", -1),
        ("depth", 2**32),
        ("deadline_ns", -5),
        ("lifespan_ns", 2**63),
        ("avoid_ros_namespace_conventions", "no"),
    ],
)
def test_bad_field_is_refused_by_name(field, value):
    with pytest.raises(QosError, match=field):
        QosProfile(**{field: value})


def test_missing_field_is_named():
    d = QosProfile().to_dict()
    del d["lifespan"]
    with pytest.raises(QosError, match="lifespan"):
        QosProfile.from_dict(d)


@pytest.mark.parametrize(
    "offers,expected",
    [
        ([], ("reliable", "volatile")),
        ([QosProfile()], ("reliable", "volatile")),
        ([QosProfile(reliability="best_effort")], ("best_effort", "volatile")),
        ([QosProfile(), QosProfile(reliability="best_effort")], ("best_effort", "volatile")),
        ([QosProfile(durability="transient_local")] * 2, ("reliable", "transient_local")),
        ([QosProfile(durability="transient_local"), QosProfile()], ("reliable", "volatile")),
    ],
)
def test_request_adapts_to_offers_like_rosbag2(offers, expected):
    assert adapt_request_to_offers(offers) == expected
