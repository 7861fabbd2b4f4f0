"""The replay's fast CDR field readers agree with rosbags' deserialiser, or step aside."""

from pathlib import Path
import random

from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.serialization import serialize_message
from robodyn_ros.bag import BagReader
from robodyn_ros.bag.cdr import (
    applied_input_fields, odometry_fields, twist_fields, twist_stamped_fields)
from robodyn_ros.bag.typestore import TYPESTORE

from std_msgs.msg import Float64MultiArray, MultiArrayDimension

DATA = Path(__file__).resolve().parent / 'data'


def _vec(v):
    return (v.x, v.y, v.z)


def test_random_messages_match_rosbags():
    rng = random.Random(3)
    for _ in range(300):
        frame = 'f' * rng.randrange(0, 13)
        child = 'c' * rng.randrange(0, 13)
        odom = Odometry()
        odom.header.stamp.sec = rng.randrange(0, 2**31)
        odom.header.stamp.nanosec = rng.randrange(0, 10**9)
        odom.header.frame_id = frame
        odom.child_frame_id = child
        for name in ('x', 'y', 'z'):
            setattr(odom.pose.pose.position, name, rng.uniform(-1e3, 1e3))
            setattr(odom.twist.twist.linear, name, rng.uniform(-5, 5))
            setattr(odom.twist.twist.angular, name, rng.uniform(-5, 5))
        odom.pose.pose.orientation.z = rng.uniform(-1, 1)
        odom.pose.pose.orientation.w = rng.uniform(-1, 1)
        odom.pose.covariance = [rng.random() for _ in range(36)]
        data = serialize_message(odom)
        ref = TYPESTORE.deserialize_cdr(data, 'nav_msgs/msg/Odometry')
        stamp, pose, twist = odometry_fields(data)
        assert stamp == ref.header.stamp.sec * 10**9 + ref.header.stamp.nanosec
        q = ref.pose.pose.orientation
        assert pose == _vec(ref.pose.pose.position) + (q.x, q.y, q.z, q.w)
        assert twist == _vec(ref.twist.twist.linear) + _vec(ref.twist.twist.angular)

        stamped = TwistStamped()
        stamped.header = odom.header
        stamped.twist = odom.twist.twist
        data = serialize_message(stamped)
        ref = TYPESTORE.deserialize_cdr(data, 'geometry_msgs/msg/TwistStamped')
        stamp, fields = twist_stamped_fields(data)
        assert stamp == ref.header.stamp.sec * 10**9 + ref.header.stamp.nanosec
        assert fields == _vec(ref.twist.linear) + _vec(ref.twist.angular)
        assert twist_fields(serialize_message(stamped.twist)) == fields


def test_not_plain_little_endian_cdr_is_left_to_rosbags():
    data = serialize_message(Odometry())
    big_endian = b'\x00\x00' + data[2:]
    assert odometry_fields(big_endian) is None
    assert odometry_fields(data[:40]) is None
    assert twist_stamped_fields(data[:10]) is None
    assert twist_fields(serialize_message(Twist())[:20]) is None


def test_golden_odometry_matches_rosbags():
    bag = DATA / 'bicycle_slalom'
    with BagReader(bag) as reader:
        for _, _, data in reader.messages(['/odom']):
            ref = reader.decode('nav_msgs/msg/Odometry', data)
            _, pose, twist = odometry_fields(data)
            assert pose[:2] == (ref.pose.pose.position.x, ref.pose.pose.position.y)
            assert twist[5] == ref.twist.twist.angular.z


def _array(label, data, dims=1):
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=label, size=len(data), stride=len(data))
                      for _ in range(dims)]
    msg.data = list(data)
    return serialize_message(msg)


def test_applied_input_rows_match_rosbags():
    rng = random.Random(5)
    for _ in range(300):
        label = ','.join('n' * rng.randrange(1, 9) for _ in range(rng.randrange(1, 7)))
        data = [rng.uniform(-1e9, 1e9) for _ in range(rng.randrange(1, 9))]
        raw = _array(label, data)
        ref = TYPESTORE.deserialize_cdr(raw, 'std_msgs/msg/Float64MultiArray')
        assert applied_input_fields(raw) == (ref.layout.dim[0].label, tuple(ref.data))
    assert applied_input_fields(_array('a,b', [1.0, 2.0], dims=0)) is None  # not one dim
    assert applied_input_fields(_array('a,b', [1.0, 2.0], dims=2)) is None
    raw = _array('stamp_sec,stamp_nanosec,reset_epoch,v,omega', [1.0, 2.0, 0.0, 0.5, 0.1])
    assert applied_input_fields(b'\x00\x00' + raw[2:]) is None  # big endian: rosbags decodes
    for cut in (10, 20, len(raw) - 1):
        assert applied_input_fields(raw[:cut]) is None


def test_golden_applied_inputs_match_rosbags():
    for bag in ('diff_drive_figure_eight', 'bicycle_slalom'):
        with BagReader(DATA / bag) as reader:
            rows = 0
            for _, _, data in reader.messages(['/cmd_input_applied']):
                ref = reader.decode('std_msgs/msg/Float64MultiArray', data)
                assert applied_input_fields(data) == (ref.layout.dim[0].label, tuple(ref.data))
                rows += 1
            assert rows > 100
