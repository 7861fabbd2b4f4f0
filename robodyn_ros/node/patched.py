"""
Reused serialised messages: a message's CDR bytes with the per-tick fields written in place.

``Publisher.publish(msg)`` converts every field of a Python message to C before the
middleware serialises it; ``publish(bytes)`` hands finished CDR to the middleware, which
costs a fraction of that. A ``PatchedMessage`` holds the bytes of a template message (frame
ids, covariances: what changes only with a parameter) and rewrites the few fields a tick
changes (stamp, pose, twist) at their offsets, so the bytes published are exactly
``serialize_message(msg)`` of the message with those values.

The offsets come from rclpy's own serialiser through the sentinel template shared with the bag
output (``robodyn_ros.cdr_patch``), not from a layout written here.

A fleet publishes the same few messages for every robot each tick: ``PatchedBatch`` holds the
robots' templates of one message kind in one buffer and writes every robot's fields with one
numpy assignment per field type (``ScatteredFields``: the fields' bytes at their offsets), then
cuts the buffer into the robots' messages; ``ScatteredFields`` alone patches one message with
many rows of fields (the fleet's TFMessage, one transform per robot).
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np
from rclpy.serialization import serialize_message
from robodyn_ros.cdr_patch import PatchTemplate, sentinel as _sentinel

__all__ = ['PatchedMessage', 'PatchedBatch', 'ScatteredFields']
_ = _sentinel  # the sentinels the tests check for distinctness


def _resolve(msg: Any, path: str) -> Any:
    """
    Return a setter of the field at a dotted path (``'pose.position.x'``).

    The last part may index a sequence field of the template (``'position[1]'``: its element 1,
    written in place; the template's sequence has that element already).
    """
    *parents, name = path.split('.')
    for part in parents:
        msg = getattr(msg, part)
    if name.endswith(']'):
        name, index = name[:-1].split('[')
        sequence, position = getattr(msg, name), int(index)

        def set_item(value: Any) -> None:
            sequence[position] = value
        return set_item
    return lambda value: setattr(msg, name, value)


class PatchedMessage:
    """
    A template message, serialised once, with ``fields`` rewritten per publish.

    :param msg: the template message (owned by this object from now on); its per-tick fields
        are overwritten, its other fields are published as they are.
    :param fields: dotted paths of the per-tick fields and their struct codes, in the order
        ``with_values`` takes the values: ``'d'`` float64, ``'i'`` int32, ``'I'`` uint32. A
        path may end in an element of a sequence the template holds (``'position[0]'``).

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
        for setter, value in zip(self._setters, values):
            setter(value)

    @property
    def template(self) -> PatchTemplate:
        """Return the sentinel patcher (its bytes and the fields' offsets)."""
        return self._template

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


#: numpy dtype of each struct code a patched field may have (``cdr_patch.CODES``).
_DTYPES = {'d': np.dtype('<f8'), 'i': np.dtype('<i4'), 'I': np.dtype('<u4')}


class ScatteredFields:
    """
    A byte buffer with rows of fields written at once (one numpy assignment per field type).

    :param data: the serialised bytes (a template's, ``PatchTemplate.data``).
    :param codes: the struct code of each of the k fields of a row.
    :param offsets: (rows, k) byte offsets of the fields in ``data`` (from the templates).
    """

    def __init__(self, data: bytes, codes: Sequence[str], offsets: Any) -> None:
        offsets = np.asarray(offsets, dtype=np.intp).reshape(-1, len(codes))
        self.rows = offsets.shape[0]
        self.buffer = np.frombuffer(bytearray(data), dtype=np.uint8)
        self._groups = []  # (dtype, the code's field indices, byte index of each value byte)
        for code in sorted(set(codes)):
            dtype = _DTYPES[code]
            fields = [j for j, c in enumerate(codes) if c == code]
            index = (offsets[:, fields, None] + np.arange(dtype.itemsize)).reshape(-1)
            self._groups.append((dtype, fields, index))

    def write(self, values: Sequence[Any]) -> None:
        """Write field j of every row: ``values[j]`` is a (rows,) sequence or one value for all."""
        for dtype, fields, index in self._groups:
            block = np.empty((self.rows, len(fields)), dtype=dtype)
            for column, j in enumerate(fields):
                block[:, column] = values[j]
            self.buffer[index] = block.view(np.uint8).reshape(-1)

    def tobytes(self) -> bytes:
        """Return the buffer's bytes."""
        return self.buffer.tobytes()


class PatchedBatch:
    """
    The templates of one message kind for many robots (same fields), patched together.

    :param templates: ready ``cdr_patch.PatchTemplate`` objects with the same codes, one per
        robot; their bytes are copied (later renders of a template do not change the batch).
    """

    def __init__(self, templates: Sequence[Any]) -> None:
        codes = templates[0].codes
        if any(t.codes != codes for t in templates):
            raise ValueError('a batch needs templates with the same fields')
        datas = [t.data for t in templates]
        starts = np.cumsum([0] + [len(d) for d in datas])
        offsets = np.array([t.offsets for t in templates], dtype=np.intp).reshape(
            len(templates), len(codes)) + starts[:-1, None]
        self._fields = ScatteredFields(b''.join(datas), codes, offsets)
        self._bounds = list(zip(starts[:-1].tolist(), starts[1:].tolist()))

    def __len__(self) -> int:
        """Return the number of messages (robots)."""
        return len(self._bounds)

    def render(self, values: Sequence[Any]) -> list[bytes]:
        """
        Return every robot's message bytes with field j set to ``values[j]``.

        ``values[j]`` is a (robots,) sequence, or one value for every robot (a stamp).
        """
        self._fields.write(values)
        whole = self._fields.tobytes()
        return [whole[start:end] for start, end in self._bounds]
