"""delta_protocol.held_references against a list model, and the header stamp read without
decoding (delta_ros.wire.header_stamp_ns) against the full decoder."""

import random

import pytest

from delta_protocol.held_references import HeldReferences
from delta_ros.wire import (
    JointTrajectoryWire,
    WireError,
    decode_joint_trajectory,
    header_stamp_ns,
)

MS = 1_000_000


def test_due_takes_the_leading_messages_within_reach_in_arrival_order():
    held = HeldReferences(ahead_ns=20 * MS)
    for stamp in (0, 100, 200, 150):  # ms; the last arrived out of order
        assert held.hold(stamp * MS, f"w{stamp}".encode())
    assert held.due(0) == [b"w0"]
    assert held.due(79 * MS) == []  # 100 is 21 ms beyond 79
    assert held.due(80 * MS) == [b"w100"]
    assert held.due(180 * MS) == [b"w200", b"w150"]  # 150 waited behind 200
    assert len(held) == 0 and held.due(10**12) == [] and held.next() is None


def test_next_takes_the_oldest_and_holding_beyond_most_drops_it():
    held = HeldReferences(ahead_ns=0, most=2)
    assert held.hold(5, b"a") and held.hold(3, b"b")
    assert not held.hold(9, b"c")  # a dropped
    assert held.next() == b"b" and held.next() == b"c" and held.next() is None


@pytest.mark.parametrize("ahead, most", [(-1, 10), (0, 0)])
def test_bad_arguments_are_refused(ahead, most):
    with pytest.raises(ValueError):
        HeldReferences(ahead, most)


def test_random_operations_match_a_list_model():
    rng = random.Random(7)
    for _ in range(200):
        ahead, most = rng.randrange(0, 50), rng.randrange(1, 8)
        held, model = HeldReferences(ahead, most), []
        for step in range(60):
            op = rng.random()
            if op < 0.5:
                stamp, data = rng.randrange(0, 300), bytes([step])
                model.append((stamp, data))
                kept = len(model) <= most
                model = model[-most:]
                assert held.hold(stamp, data) is kept
            elif op < 0.8:
                until, out = rng.randrange(0, 300), []
                while model and model[0][0] <= until + ahead:
                    out.append(model.pop(0)[1])
                assert held.has_due(until) is bool(out)
                assert held.due(until) == out
            else:
                assert held.next() == (model.pop(0)[1] if model else None)
            assert len(held) == len(model)


def test_the_header_stamp_is_the_decoders():
    wire = JointTrajectoryWire(["joint1", "joint2", "joint3"], frame_id="base")
    for start_ns in (0, 1, 999_999_999, 1_000_000_000, 123 * MS + 7, 2**31 * 1_000_000_000 - 1):
        data = wire.encode(start_ns, [0, MS], [[0.0] * 3] * 2, [[0.0] * 3] * 2, [[0.0] * 3] * 2)
        assert header_stamp_ns(data) == decode_joint_trajectory(data).start_ns == start_ns
    with pytest.raises(WireError):
        header_stamp_ns(b"\x00\x01\x00\x00\x01\x00")  # too short for a stamp
    with pytest.raises(WireError):
        header_stamp_ns(b"\x00\x00\x00\x00" + bytes(8))  # big-endian CDR
