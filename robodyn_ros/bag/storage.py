"""
The bag layer's storage API in one import (``reader``, ``writer``, ``qos``, ``typestore``).

Kept for callers that import from here; the definitions live in those modules.
"""

from robodyn_ros.bag.qos import qos_from_rosbags, qos_to_rosbags, QosSpec, RELIABLE_10
from robodyn_ros.bag.reader import (
    BagReader, detect_storage, MAGIC_MCAP, MAGIC_SQLITE3, MAGIC_ZSTD, METADATA_VERSION,
    TopicInfo)
from robodyn_ros.bag.typestore import knows_type, message_class, serialize, type_hash, TYPESTORE
from robodyn_ros.bag.writer import BagWriter, STORAGES

__all__ = [
    'BagReader', 'BagWriter', 'detect_storage', 'knows_type', 'MAGIC_MCAP', 'MAGIC_SQLITE3',
    'MAGIC_ZSTD', 'message_class', 'METADATA_VERSION', 'qos_from_rosbags', 'qos_to_rosbags',
    'QosSpec', 'RELIABLE_10', 'serialize', 'STORAGES', 'TopicInfo', 'type_hash', 'TYPESTORE',
]
