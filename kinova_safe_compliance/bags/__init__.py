"""Bag I/O with rosbags (no ROS import): standard rosbag2 bags read into arrays and written."""

from kinova_safe_compliance.bags.io import (
    FLUSH_INTERVAL_S,
    TYPESTORE,
    BagError,
    BagRecoveredWarning,
    BagWriter,
    TopicData,
    bag_topics,
    deserialize,
    iter_messages,
    qos_profile,
    read_bag,
)
from kinova_safe_compliance.bags.order import header_stamp_ns, in_stamp_order

__all__ = ["BagError", "BagRecoveredWarning", "BagWriter", "FLUSH_INTERVAL_S", "TYPESTORE", "TopicData", "bag_topics",
           "deserialize", "header_stamp_ns", "in_stamp_order", "iter_messages", "qos_profile", "read_bag"]
