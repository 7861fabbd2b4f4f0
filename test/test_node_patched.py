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
    patterns = [struct.pack('<' + code, _sentinel(code, i, family))
                for family in (0, 1) for i, (_, code) in enumerate(ODOM_FIELDS)]
    assert len(set(patterns)) == len(patterns)


def _fake_cdr(values, stale=None):
    """
    Return plain-CDR-like bytes: header, 4 padding bytes, int32, padding, two float64.

    The padding after the header holds ``stale`` bytes (uninitialised memory that kept an old
    value) or zeros. Offsets: int32 at 8, the floats at 16 and 24.
    """
    pad = stale if stale is not None else bytes(4)
    return (b'\x00\x01\x00\x00' + pad + struct.pack('<i', values[0]) + bytes(4)
            + struct.pack('<dd', values[1], values[2]))


def test_a_stale_sentinel_in_uninitialised_padding_does_not_hide_the_field():
    # The padding holds the first set's sentinel of field 0 in every serialisation, as a
    # buffer reused from an earlier serialisation may: the field is still found at 8.
    from robodyn_ros.cdr_patch import PatchTemplate
    codes = ['i', 'd', 'd']
    stale = struct.pack('<i', _sentinel('i', 0))
    template = PatchTemplate(codes, lambda values: _fake_cdr(values, stale))
    assert template.ready, template.reason
    assert template.offsets == [8, 16, 24]
    data = template.render(-7, 1.5, -0.0)
    assert struct.unpack_from('<i', data, 8) == (-7,)
    assert struct.unpack_from('<dd', data, 16) == (1.5, -0.0)


def test_a_field_written_twice_is_not_patched():
    # A value the serialiser really writes at two places (both sets follow it) is refused.
    from robodyn_ros.cdr_patch import PatchTemplate

    def twice(values):
        return _fake_cdr(values, struct.pack('<i', values[0]))

    template = PatchTemplate(['i', 'd', 'd'], twice)
    assert not template.ready
    assert 'sentinel found 2 times' in template.reason


def test_a_batch_of_templates_renders_each_robots_message():
    # Robots with different frame ids (so different lengths and offsets) in one buffer: each
    # robot's bytes deserialise to its own message with its own values, bit for bit.
    from robodyn_ros.node.patched import PatchedBatch
    makers = [lambda: _odom(), lambda: _odom('r1/odom', 'r1/base_footprint', 0.25),
              lambda: _odom('a/much/longer/odom_frame_name', 'b', -3.0)]
    batch = PatchedBatch([PatchedMessage(make(), ODOM_FIELDS).template for make in makers])
    rng = random.Random(5)
    for k in range(50):
        sec, nanosec = divmod(k * 20_000_000 + rng.randrange(10 ** 12), 1_000_000_000)
        columns = [[SPECIAL[(k + i + r) % len(SPECIAL)] if k % 5 == 0
                    else rng.uniform(-1e3, 1e3) for r in range(len(makers))]
                   for i in range(len(ODOM_FIELDS) - 2)]
        got = batch.render([sec, nanosec, *columns])
        assert len(got) == len(makers)
        for r, (make, data) in enumerate(zip(makers, got)):
            expected = make()
            values = [sec, nanosec, *(column[r] for column in columns)]
            for (path, _), value in zip(ODOM_FIELDS, values):
                _set(expected, path, value)
            assert len(data) == len(serialize_message(expected))
            back = deserialize_message(data, Odometry)
            assert back == expected
            for (path, code), value in zip(ODOM_FIELDS, values):
                if code == 'd':
                    assert _get(back, path).hex() == value.hex(), path


def test_scattered_rows_patch_one_tf_message_of_many_transforms():
    tf2_msgs = pytest.importorskip('tf2_msgs.msg', reason='tf2_msgs (built by ./robodyn setup)')
    from geometry_msgs.msg import TransformStamped
    from robodyn_ros.cdr_patch import PatchTemplate
    from robodyn_ros.node.outputs import TF_FIELDS
    from robodyn_ros.node.patched import ScatteredFields
    names = ['a', 'robot_two', 'c3']

    def build(values):
        msg = tf2_msgs.TFMessage(transforms=[TransformStamped() for _ in names])
        for row, (tf, name) in enumerate(zip(msg.transforms, names)):
            tf.header.frame_id, tf.child_frame_id = f'{name}/odom', f'{name}/base_link'
            for (path, _), value in zip(TF_FIELDS, values[row * 6:(row + 1) * 6]):
                _set(tf, path, value)
        return msg

    codes = [code for _, code in TF_FIELDS] * len(names)
    template = PatchTemplate(codes, lambda values: serialize_message(build(values)))
    assert template.ready
    rows = ScatteredFields(template.data, codes[:6], template.offsets)
    values = (17, 123, [1.5, -2.0, 3.25], [0.0, -0.0, 1e300], [0.1, 0.2, 0.3], [0.9, 0.8, 0.7])
    rows.write(values)
    expected = build([v[r] if isinstance(v, list) else v for r in range(len(names))
                      for v in values])
    back = deserialize_message(rows.tobytes(), tf2_msgs.TFMessage)
    assert back == expected
    assert back.transforms[1].transform.translation.y.hex() == (-0.0).hex()
