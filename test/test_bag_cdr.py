"""The replay's fast CDR field readers agree with rosbags' deserialiser, or step aside."""

from pathlib import Path
import random

from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.serialization import serialize_message
from robodyn_ros.bag import BagReader
from robodyn_ros.bag.cdr import odometry_fields, twist_fields, twist_stamped_fields
from robodyn_ros.bag.typestore import TYPESTORE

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
