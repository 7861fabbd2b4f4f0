"""
robodyn_ros.bag: rosbag2 bags on top of rosbags, offline replay and comparison.

The only package that imports rosbags. ``reader`` and ``writer`` read and write bags (``qos``
and ``typestore`` are what they share); ``recording`` loads what a replay needs (``topics``,
``decode``), ``replay`` steps the core through a bag's commands as sim_node does (``start``,
``feed``), ``compare`` measures a replay against the recorded odometry, ``output`` writes a
replay as a bag, ``synthetic`` builds bags from arrays.
"""

from robodyn_ros.bag.errors import (
    BagError, BagExistsError, BagFormatError, BagInterruptedError, BagNotFoundError,
    BagWriteError, TopicNotFoundError, TopicTypeError, UnsupportedSerializationError)
from robodyn_ros.bag.qos import QosSpec
from robodyn_ros.bag.reader import BagReader, detect_storage, TopicInfo
from robodyn_ros.bag.writer import BagWriter, STORAGES

__all__ = [
    'BagError', 'BagExistsError', 'BagFormatError', 'BagInterruptedError', 'BagNotFoundError',
    'BagWriteError',
    'TopicNotFoundError', 'TopicTypeError', 'UnsupportedSerializationError',
    'BagReader', 'BagWriter', 'detect_storage', 'QosSpec', 'STORAGES', 'TopicInfo',
]
