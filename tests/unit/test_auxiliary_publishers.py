"""The plant's auxiliary topics: the messages it publishes as bytes are those it published typed
(PointStamped, JointState, MarkerArray, TFMessage), on the same decimated steps; a topic with no
subscription is skipped from step 1 on, its count asked again after LISTENERS_REFRESH_S of
wall time; step 0 and a re-sent state go out whoever listens."""

from __future__ import annotations

import numpy as np
import pytest
from geometry_msgs.msg import PointStamped
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import MarkerArray

from delta_ros.stamps import stamp_from_ns
from delta_sim.description import DeltaDescription
from delta_sim.disturbance import TriangleWave
from delta_sim.kinematics import DeltaKinematics
from delta_sim.params import default_robot_params
from delta_sim.plant import Plant
from delta_sim.ros import auxiliary
from delta_sim.ros.auxiliary import AuxiliaryPublishers, Listeners
from delta_sim.ros.markers import robot_marker_array
from delta_sim.ros.robot_tf import RobotStatePublisher, transform_message

P = default_robot_params()
KIN = DeltaKinematics(P)
JOINTS = ("joint1", "joint2", "joint3")
H = 1e-3


class FakePublisher:
    def __init__(self, kind, topic):
        self.kind, self.topic = kind, topic
        self.sent: list = []
        self.subscriptions = 0
        self.asked = 0

    def publish(self, msg):
        self.sent.append(msg)

    def get_subscription_count(self):
        self.asked += 1
        return self.subscriptions


class FakeNode:
    def __init__(self):
        self.publishers: dict[str, FakePublisher] = {}

    def create_publisher(self, kind, topic, qos):
        self.publishers[topic] = FakePublisher(kind, topic)
        return self.publishers[topic]


class Clock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


@pytest.fixture
def clock(monkeypatch):
    fake = Clock()
    monkeypatch.setattr(auxiliary.time, "monotonic", fake)
    return fake


def _aux(node, aux_every=10, marker_every=50, tf_every=20, max_wait_ns=0):
    plant = Plant(P, disturbance=TriangleWave([15.0, 15.0, 15.0], 1.5, [0.0, 2.1, 4.2]))
    robot_tf = RobotStatePublisher(node, DeltaDescription(P))
    return AuxiliaryPublishers(
        node, JOINTS, KIN, plant, aux_every, marker_every, robot_tf, tf_every, max_wait_ns
    ), plant


def _measured(k):
    p = np.array([0.1 * np.sin(0.01 * k), 0.1 * np.cos(0.013 * k), -0.9 + 0.05 * np.sin(0.007 * k)])
    return KIN.inverse(p)


def _typed(sent, kind):
    return [m if isinstance(m, kind) else deserialize_message(m, kind) for m in sent]


def _roundtrip(msg):
    return deserialize_message(serialize_message(msg), type(msg))


def test_the_bytes_are_the_typed_messages_of_the_decimated_steps(clock):
    node = FakeNode()
    aux, plant = _aux(node)
    for pub in node.publishers.values():
        pub.subscriptions = 1
    path, expected = (
        [],
        {"/platform_pose": [], "/plant/disturbance": [], "/robot_markers": [], "/tf": []},
    )
    description = DeltaDescription(P)
    for k in range(0, 230):
        measured = _measured(k)
        stamp_ns = k * 1_000_000
        aux.publish(k, k * H, measured, stamp_ns, False)
        # what the typed publisher did
        stamp = stamp_from_ns(stamp_ns)
        p = KIN.forward(measured)
        if k % 10 == 0:
            pose = PointStamped()
            pose.header.stamp, pose.header.frame_id = stamp, "base"
            pose.point.x, pose.point.y, pose.point.z = (float(v) for v in p)
            expected["/platform_pose"].append(pose)
            dist = JointState(name=list(JOINTS))
            dist.header.stamp = stamp
            dist.effort = [float(v) for v in plant.disturbance.torque(k * H)]
            expected["/plant/disturbance"].append(dist)
        if k % 50 == 0:
            path.append(p)
            expected["/robot_markers"].append(robot_marker_array(KIN, measured, p, path, stamp))
        if k % 20 == 0:
            expected["/tf"].append(transform_message(description.transforms(measured, p), stamp))
    kinds = {
        "/platform_pose": PointStamped,
        "/plant/disturbance": JointState,
        "/robot_markers": MarkerArray,
        "/tf": TFMessage,
    }
    for topic, kind in kinds.items():
        sent = node.publishers[topic].sent
        assert all(isinstance(m, bytes) for m in sent), topic
        assert _typed(sent, kind) == [_roundtrip(m) for m in expected[topic]], topic
    assert [len(m) for m in (expected["/platform_pose"], expected["/tf"])] == [23, 12]


def test_the_trace_keeps_400_positions():
    node = FakeNode()
    aux, _ = _aux(node, marker_every=1)
    node.publishers["/robot_markers"].subscriptions = 1
    for k in range(450):
        aux.publish(k, k * H, _measured(k), k * 1_000_000, False)
    last = deserialize_message(node.publishers["/robot_markers"].sent[-1], MarkerArray)
    trace = last.markers[4].points
    assert len(trace) == 400
    first = KIN.forward(_measured(50))
    assert (trace[0].x, trace[0].y, trace[0].z) == tuple(float(v) for v in first)


def test_an_unheard_topic_is_skipped_from_step_1_and_a_late_subscriber_is_served(clock):
    node = FakeNode()
    aux, _ = _aux(node, aux_every=1, marker_every=1, tf_every=1)
    pubs = {
        t: node.publishers[t]
        for t in ("/platform_pose", "/plant/disturbance", "/robot_markers", "/tf")
    }
    aux.publish(0, 0.0, _measured(0), 0, False)
    aux.publish(0, 0.0, _measured(0), 0, True)  # a re-sent step 0: pose and disturbance again
    assert [len(p.sent) for p in pubs.values()] == [2, 2, 1, 1]
    assert all(p.asked == 0 for p in pubs.values())
    for k in range(1, 50):
        clock.now += 0.01
        aux.publish(k, k * H, _measured(k), k * 1_000_000, False)
    assert [len(p.sent) for p in pubs.values()] == [2, 2, 1, 1]  # nobody listens
    assert all(p.asked == 1 for p in pubs.values())  # counted once in 0.49 s
    pubs["/tf"].subscriptions = pubs["/plant/disturbance"].subscriptions = 1
    clock.now += auxiliary.LISTENERS_REFRESH_S  # the count is asked again
    for k in range(50, 60):
        aux.publish(k, k * H, _measured(k), k * 1_000_000, False)
    assert [len(p.sent) for p in pubs.values()] == [2, 12, 1, 11]
    tf = deserialize_message(pubs["/tf"].sent[-1], TFMessage)
    assert {t.header.stamp.nanosec for t in tf.transforms} == {59_000_000}
    pubs["/tf"].subscriptions = 0
    clock.now += auxiliary.LISTENERS_REFRESH_S
    aux.publish(60, 0.06, _measured(60), 60_000_000, False)
    assert len(pubs["/tf"].sent) == 11 and len(pubs["/plant/disturbance"].sent) == 13


def test_listeners_ask_again_after_the_refresh_period():
    pub = FakePublisher(None, "/x")
    listeners = Listeners(pub, refresh_s=1.0)
    assert not listeners.any(10.0) and pub.asked == 1
    pub.subscriptions = 2
    assert not listeners.any(10.999) and pub.asked == 1
    assert listeners.any(11.0) and pub.asked == 2


def test_held_pieces_go_out_as_published_ones_whatever_the_idle_time(clock):
    """Realtime holds a step's pieces and flushes them in the idle time it has left: however
    little that is, the same messages go out in the same order per topic as lockstep's."""
    published, held = FakeNode(), FakeNode()
    aux, _ = _aux(published)
    aux_held, _ = _aux(held, max_wait_ns=5_000_000)
    ticks = [0]

    def monotonic_ns():  # every look at the clock is 0.1 ms later: each piece costs 0.1 ms
        ticks[0] += 100_000
        return ticks[0]

    aux_held.queue.clock = monotonic_ns
    for pub in (*published.publishers.values(), *held.publishers.values()):
        pub.subscriptions = 1
    rng = np.random.default_rng(3)
    longest = 0
    for k in range(400):
        ticks[0] = max(ticks[0], k * 1_000_000)
        args = (k, k * H, _measured(k), k * 1_000_000, False)
        aux.publish(*args)
        aux_held.hold(*args)
        # some periods leave no idle time, some a little, some plenty
        aux_held.flush(ticks[0] + int(rng.choice([0, 150_000, 10**9])))
        longest = max(longest, len(aux_held.queue))
    aux_held.flush()  # the run's end
    assert longest >= 2  # pieces did wait for a later window
    for topic, pub in published.publishers.items():
        assert len(pub.sent) > 0 and held.publishers[topic].sent == pub.sent, topic


def test_a_held_disturbance_is_the_one_of_its_step_after_a_live_change(clock):
    node = FakeNode()
    aux, plant = _aux(node, max_wait_ns=10**9)
    for pub in node.publishers.values():
        pub.subscriptions = 1
    aux.hold(10, 10 * H, _measured(10), 10_000_000, False)  # the pose and disturbance are due
    expected = [float(v) for v in plant.disturbance.torque(10 * H)]
    plant.disturbance = TriangleWave([40.0, 40.0, 40.0], 3.0, [0.0, 0.0, 0.0])  # a live change
    aux.flush()
    sent = deserialize_message(node.publishers["/plant/disturbance"].sent[-1], JointState)
    assert list(sent.effort) == expected
    assert expected != [float(v) for v in plant.disturbance.torque(10 * H)]
