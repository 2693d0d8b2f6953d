"""rosbag2-compatible MCAP bags (ROS 2 Jazzy layout), written and read without rosbag2.

- :class:`BagWriter` writes a bag directory as ``ros2 bag record -s mcap`` does.
- :func:`read_bag` decodes a bag (ours or a real one) into numpy arrays per topic;
  :func:`open_bag` and :func:`iter_messages` give its metadata and raw messages. All three
  verify the bag first (:mod:`delta_bag.integrity`) and refuse a damaged or short one with
  :class:`BagIntegrityError`, unless asked to salvage its intact chunks.
- :func:`reindex` repairs a bag whose recorder was killed, losing nothing intact.
- :mod:`delta_bag.storage`: which storage and compression forms are read.
- :mod:`delta_bag.qos`, :mod:`delta_bag.metadata`, :mod:`delta_bag.msgdefs`: the
  QoS, metadata.yaml (version 9) and message-definition forms rosbag2 uses.

No rclpy here; the recorder and replay nodes are ``delta_bag.recorder_node`` and
``delta_bag.replay_node``.
"""

from delta_bag.errors import (
    BagError,
    BagExistsError,
    BagFormatError,
    BagIntegrityError,
    BagUnsupportedError,
    DefinitionNotFoundError,
    QosError,
)
from delta_bag.integrity import BagIntegrity, LostRegion
from delta_bag.metadata import (
    BagMetadata,
    FileInformation,
    TopicInformation,
    TopicMetadata,
    parse_metadata_yaml,
    read_metadata,
)
from delta_bag.qos import QosProfile
from delta_bag.reader import BagContents, RawMessage, TopicData, iter_messages, open_bag, read_bag
from delta_bag.reindex import reindex
from delta_bag.writer import BagWriter

__all__ = [
    "BagError",
    "BagExistsError",
    "BagFormatError",
    "BagIntegrityError",
    "BagUnsupportedError",
    "BagIntegrity",
    "LostRegion",
    "DefinitionNotFoundError",
    "QosError",
    "BagMetadata",
    "FileInformation",
    "TopicInformation",
    "TopicMetadata",
    "parse_metadata_yaml",
    "read_metadata",
    "QosProfile",
    "BagContents",
    "RawMessage",
    "TopicData",
    "iter_messages",
    "open_bag",
    "read_bag",
    "reindex",
    "BagWriter",
]
