"""
The ROS 2 Jazzy message definitions the bag layer reads, writes and hashes (rosbags typestore).

One typestore for the whole layer: the reader decodes with it, the writer takes each topic's
message definition and RIHS01 type hash from it, and tools build messages from its classes.
"""

from __future__ import annotations

from typing import Any

from rosbags.typesys import get_typestore, Stores

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
"""Message definitions, type hashes and CDR (de)serialisers of ROS 2 Jazzy."""


def serialize(msg: Any, msgtype: str) -> bytes:
    """Serialise a rosbags message object of a Jazzy type into CDR bytes."""
    return bytes(TYPESTORE.serialize_cdr(msg, msgtype))


def message_class(msgtype: str) -> Any:
    """Return the rosbags dataclass of a Jazzy message type (to build messages to write)."""
    return TYPESTORE.types[msgtype]


def type_hash(msgtype: str) -> str:
    """Return the RIHS01 type hash of a Jazzy message type."""
    return str(TYPESTORE.hash_rihs01(msgtype))


def knows_type(msgtype: str) -> bool:
    """Tell whether a message type has a Jazzy definition (and so can be written)."""
    return msgtype in TYPESTORE.fielddefs
