"""
Reused serialised messages: a message's CDR bytes with the per-tick fields written in place.

``Publisher.publish(msg)`` converts every field of a Python message to C before the
middleware serialises it (~9 us for an Odometry here); ``publish(bytes)`` hands finished CDR
to the middleware (~1 us). A ``PatchedMessage`` holds the bytes of a template message (frame
ids, covariances: what changes only with a parameter) and rewrites the few fields a tick
changes (stamp, pose, twist) at their offsets, so the bytes published are exactly
``serialize_message(msg)`` of the message with those values.

The offsets come from rclpy's own serialiser through the sentinel template shared with the bag
output (``robodyn_ros.cdr_patch``), not from a layout written here.
"""

from __future__ import annotations

from typing import Any, Sequence

from rclpy.serialization import serialize_message
from robodyn_ros.cdr_patch import PatchTemplate, sentinel as _sentinel

__all__ = ['PatchedMessage']
_ = _sentinel  # the sentinels the tests check for distinctness


def _resolve(msg: Any, path: str) -> tuple[Any, str]:
    """Return (the sub-message holding the field, the field name) for a dotted path."""
    *parents, name = path.split('.')
    for part in parents:
        msg = getattr(msg, part)
    return msg, name


class PatchedMessage:
    """
    A template message, serialised once, with ``fields`` rewritten per publish.

    :param msg: the template message (owned by this object from now on); its per-tick fields
        are overwritten, its other fields are published as they are.
    :param fields: dotted paths of the per-tick fields and their struct codes, in the order
        ``with_values`` takes the values: ``'d'`` float64, ``'i'`` int32, ``'I'`` uint32.

    If the serialised form is not little-endian CDR or a field's offset is not unique,
    ``with_values`` sets the fields on the message and returns the message instead (the
    publisher then converts it as usual): the same data, without the shortcut.
    """

    def __init__(self, msg: Any, fields: Sequence[tuple[str, str]]) -> None:
        self.message = msg
        self._setters = [_resolve(msg, path) for path, _ in fields]
        self._template = PatchTemplate([code for _, code in fields], self._serialise,
                                       [path for path, _ in fields])

    def _serialise(self, values: list[Any]) -> bytes:
        self._set(values)
        return serialize_message(self.message)

    def _set(self, values: Sequence[Any]) -> None:
        for (holder, name), value in zip(self._setters, values):
            setattr(holder, name, value)

    @property
    def serialised(self) -> bool:
        """Return whether ``with_values`` returns bytes (True) or the message (False)."""
        return self._template.ready

    def with_values(self, *values: Any) -> Any:
        """Return what to publish: the bytes (or the message) with the fields set to values."""
        if self._template.ready:
            return self._template.render(*values)
        self._set(values)
        return self.message
