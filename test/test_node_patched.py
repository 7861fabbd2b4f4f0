"""
PatchedMessage: the serialised messages sim_node rewrites per tick, without DDS.

The truth is rclpy's own (de)serialiser: the bytes with the per-tick fields written in place
must deserialise to a freshly built message holding the same values (every field equal, the
per-tick floats bit for bit, sign of zero included) and have the length ``serialize_message``
gives it, for the three messages and field lists the node uses (frame ids, covariances and
special floats included). Raw bytes are not compared: Fast CDR leaves alignment padding
unwritten, so two serialisations of one message may differ there.
"""

import math
import random
import struct

from geometry_msgs.msg import PoseStamped, TwistStamped
from nav_msgs.msg import Odometry
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from robodyn_ros.node.outputs import APPLIED_FIELDS, ODOM_FIELDS, POSE_FIELDS
from robodyn_ros.node.patched import _sentinel, PatchedMessage

SPECIAL = [0.0, -0.0, 1e-310, -1.5, math.pi, 1e300, math.inf, -math.inf]


def _holder(msg, path):
    *parents, name = path.split('.')
    for part in parents:
        msg = getattr(msg, part)
    return msg, name


def _set(msg, path, value):
    holder, name = _holder(msg, path)
    setattr(holder, name, value)


def _get(msg, path):
    holder, name = _holder(msg, path)
    return getattr(holder, name)


def _odom(frame='odom', child='base_link', cov=0.0):
    msg = Odometry()
    msg.header.frame_id, msg.child_frame_id = frame, child
    msg.pose.covariance = [cov * (i + 1) for i in range(36)]
    msg.twist.covariance = [-cov * i for i in range(36)]
    return msg


def _pose(frame='odom'):
    msg = PoseStamped()
    msg.header.frame_id = frame
    return msg


def _applied(frame='base_link'):
    msg = TwistStamped()
    msg.header.frame_id = frame
    return msg


@pytest.mark.parametrize('make, fields', [
    (lambda: _odom(), ODOM_FIELDS),
    (lambda: _odom('robot1/odom', 'robot1/base_footprint', 0.25), ODOM_FIELDS),
    (lambda: _pose(), POSE_FIELDS),
    (lambda: _pose('a/much/longer/odom_frame_name'), POSE_FIELDS),
    (lambda: _applied(), APPLIED_FIELDS),
    (lambda: _applied(''), APPLIED_FIELDS),
])
def test_bytes_equal_rclpy_serialisation(make, fields):
    patched = PatchedMessage(make(), fields)
    assert patched.serialised
    rng = random.Random(3)
    for k in range(300):
        sec, nanosec = divmod(k * 20_000_000 + rng.randrange(10 ** 12), 1_000_000_000)
        floats = [SPECIAL[(k + i) % len(SPECIAL)] if k % 7 == 0 else rng.uniform(-1e3, 1e3)
                  for i in range(len(fields) - 2)]
        values = [sec, nanosec, *floats]
        expected = make()
        for (path, _), value in zip(fields, values):
            _set(expected, path, value)
        got = patched.with_values(*values)
        assert isinstance(got, bytes)
        assert len(got) == len(serialize_message(expected))
        back = deserialize_message(got, type(expected))
        assert back == expected
        for (path, code), value in zip(fields, values):
            if code == 'd':
                assert _get(back, path).hex() == value.hex(), path
            else:
                assert _get(back, path) == value, path


def test_fallback_sets_the_message(monkeypatch):
    # A serialiser that is not little-endian CDR: the message itself is published instead.
    from robodyn_ros.node import patched as module
    monkeypatch.setattr(module, 'serialize_message',
                        lambda msg: b'\x00\x00' + serialize_message(msg)[2:])
    patched = PatchedMessage(_pose(), POSE_FIELDS)
    assert not patched.serialised
    msg = patched.with_values(5, 7, 1.0, 2.0, 0.0, 0.0, 0.5, 0.75)
    assert isinstance(msg, PoseStamped)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (5, 7)
    assert (msg.pose.position.x, msg.pose.orientation.w) == (1.0, 0.75)
    assert msg.header.frame_id == 'odom'


def test_bad_struct_code_and_sentinels_are_distinct():
    with pytest.raises(ValueError):
        PatchedMessage(_pose(), [('pose.position.x', 'f')])
    patterns = [struct.pack('<' + code, _sentinel(code, i))
                for i, (_, code) in enumerate(ODOM_FIELDS)]
    assert len(set(patterns)) == len(patterns)
