"""
cmd_input_applied, without DDS: the row layout and the bytes the node publishes.

The layout is checked against rows written out by hand; the bytes of the node's reused
Float64MultiArray against rclpy's own deserialiser (every value bit for bit, the label).
"""

import math
import struct

import pytest
from rclpy.serialization import deserialize_message
from robodyn_ros.core import CoreError
from robodyn_ros.core.applied import (
    applied_input_label, applied_input_row, parse_applied_input)
from robodyn_ros.node.outputs import _PatchedArray
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

SPECIAL = [0.0, -0.0, 1e-310, -1.5, math.pi, 1e300, math.inf, -math.inf]


def bits(value):
    return struct.pack('<d', value)


def test_rows_are_stamp_epoch_then_the_input_named_in_the_label():
    assert applied_input_label('diff_drive') == \
        'stamp_sec,stamp_nanosec,reset_epoch,omega_r,omega_l'
    assert applied_input_label('bicycle') == 'stamp_sec,stamp_nanosec,reset_epoch,v,phi'
    row = applied_input_row(1_700_000_000_123_456_789, 3, [0.5, -0.25])
    assert row == [1_700_000_000.0, 123_456_789.0, 3.0, 0.5, -0.25]
    label = applied_input_label('unicycle')
    assert parse_applied_input(label, row) == (1_700_000_000_123_456_789, 3.0, [0.5, -0.25])
    with pytest.raises(CoreError, match='not a cmd_input_applied row'):
        parse_applied_input('left,right', [1.0, 2.0])
    with pytest.raises(CoreError):
        parse_applied_input(label, row[:4])  # a label naming more entries than the data


@pytest.mark.parametrize('values', [
    [1_700_000_000.0, 999_999_999.0, 0.0, 0.1, -0.2],
    [0.0, 0.0, 12.0] + SPECIAL[:2],
    [4.0, 5.0, 6.0] + SPECIAL,
])
def test_the_reused_array_serialises_what_rclpy_would(values):
    label = ','.join(f'e{i}' for i in range(len(values)))
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=label, size=len(values), stride=len(values))]
    patched = _PatchedArray(msg, len(values))
    for row in (values, list(reversed(values))):
        data = patched.with_values(row)
        assert isinstance(data, bytes)
        back = deserialize_message(data, Float64MultiArray)
        assert [(d.label, d.size, d.stride) for d in back.layout.dim] == \
            [(label, len(values), len(values))]
        assert [bits(v) for v in back.data] == [bits(v) for v in row]
