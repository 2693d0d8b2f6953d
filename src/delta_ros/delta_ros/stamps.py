"""Header stamps and durations <-> integer nanoseconds (step k of period h is stamped
k * round(h * 1e9) ns)."""

from builtin_interfaces.msg import Duration, Time


def stamp_from_ns(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def duration_from_ns(ns: int) -> Duration:
    return Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def ns_from_stamp(stamp: Time | Duration) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec
