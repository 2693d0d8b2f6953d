"""A stranger's reader that stops reading, as a user's `ros2 topic echo` suspended with Ctrl-Z
or a viewer stopped in a debugger: started by tests/ros/test_stopped_reader.py.

usage: stopped_reader.py TOPIC echo|stalled

echo:    subscribes as `ros2 topic echo` does (reliable, keep-last 10), takes one message and
         stops itself (SIGSTOP): no thread of the process runs again, nothing is acknowledged.
stalled: subscribes reliable keep-all and never takes a message: the process runs, its reader's
         history fills and then refuses every later sample.
Prints "ready" once the subscription exists.
"""

import os
import signal
import sys
import time

import rclpy
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

topic, mode = sys.argv[1], sys.argv[2]
rclpy.init()
node = rclpy.create_node(f"stranger_{mode}")
if mode == "echo":
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
else:
    qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
received = []
node.create_subscription(
    Clock if topic == "/clock" else JointState, topic, lambda m: received.append(m), qos
)
print("ready", flush=True)
if mode == "stalled":
    while True:
        time.sleep(1.0)
while not received:
    rclpy.spin_once(node, timeout_sec=0.1)
print("stopping", flush=True)
os.kill(os.getpid(), signal.SIGSTOP)
time.sleep(3600)
