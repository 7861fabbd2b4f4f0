"""
A single robot's published messages, in-process: the patched bytes against rclpy's messages.

A node publishes odom, pose, joint_states, cmd_vel_applied, cmd_input_applied, ground_truth
and its TFMessage (odom -> base and map -> odom) as serialised templates with each tick's
fields written in place (``patched.PatchedMessage``, ``outputs.tf_template``). The truth is
a second node driven alike whose templates are all refused (its serialiser is made to give
big-endian headers, so it publishes the plain rclpy messages, the fallback): every message
the first node publishes, deserialised, equals the second node's field by field (the bytes
are not compared: FastCDR leaves alignment padding uninitialised). The transforms and joint
states are also checked against values written out here: the odometry pose, the map -> odom
placed by the test, the wheel speeds and their sums.
"""

import math

from geometry_msgs.msg import PoseStamped, TwistStamped
from nav_msgs.msg import Odometry
import pytest
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message, serialize_message
from rclpy.time import Time
from robodyn_ros.node.sim_node import SimNode
from rosproc import rclpy_context
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

tf2_msgs = pytest.importorskip('tf2_msgs.msg', reason='tf2_msgs (built by ./robodyn setup)')

#: The node's publishers: (owner, attribute or kind, message type).
PUBLISHERS = [('outputs', 'odom', Odometry), ('outputs', 'pose', PoseStamped),
              ('outputs', 'joints', JointState), ('outputs', 'applied', TwistStamped),
              ('outputs', 'input', Float64MultiArray),
              ('fleet', '_tf_pub', tf2_msgs.TFMessage), ('world', '_truth_pub', Odometry)]
PARAMS = {'model': 'diff_drive', 'publish_rate': 50.0, 'cmd_vel_timeout': 0.0,
          'base_frame_id': 'base_footprint', 'publish_map_odom_tf': True}
T0 = 1_700_000_000 * 10 ** 9 + 7
DT_NS = 20_000_000
#: (left, right) wheel speeds [rad/s] offered before ticks 1, 9 and 17.
SPEEDS = {1: (2.0, 3.0), 9: (-1.5, 0.25), 17: (0.0, -4.0)}
TICKS = 24
PLACED = (1.0, -2.0, 0.7)  # map -> odom, placed at rest at the origin before the first tick


class Recorder:
    """Stands in for a publisher: keeps each message's bytes, and whether bytes were given."""

    def __init__(self):
        """Start with nothing published; subscribed (its own rclpy handle)."""
        self.published = []
        self.handle = self

    def get_subscription_count(self):
        """Return one subscription: every message is published."""
        return 1

    def publish_raw(self, data):
        """Record the bytes a batch publishes through the handle."""
        self.publish(data)

    def publish(self, msg):
        """Record one message (a message is serialised now: the node reuses its object)."""
        given = isinstance(msg, bytes)
        self.published.append((given, bytes(msg) if given else serialize_message(msg)))


@pytest.fixture(scope='module')
def context():
    """One rclpy context for the module (nothing is spun)."""
    with rclpy_context() as ctx:
        yield ctx


def run_node(context, frames_change):
    """Tick a node through the schedule; return its recorders by publisher attribute."""
    node = SimNode(context=context,
                   parameter_overrides=[Parameter(k, value=v) for k, v in PARAMS.items()])
    try:
        recorders = {}
        for owner, attribute, _ in PUBLISHERS:
            recorders[attribute] = Recorder()
            if owner == 'outputs':
                node.fleet.robots[''].outputs.publishers[attribute] = recorders[attribute]
            else:
                parts = node.fleet if owner == 'fleet' else node.fleet.robots[''].world
                setattr(parts, attribute, recorders[attribute])
        node.fleet._rebuild_tf()  # what a tick publishes through, with the recorders
        node.engine.place_in_map(*PLACED)
        for k in range(1, TICKS + 1):
            stamp = T0 + k * DT_NS
            if k in SPEEDS:
                node.engine.offer_wheel_speeds(*SPEEDS[k], stamp - DT_NS)
            if k == frames_change:  # a live change: the templates are built again
                assert node.set_parameters([Parameter('odom_frame_id', value='odom_b')])[
                    0].successful
            node.tick(Time(nanoseconds=stamp))
        return recorders
    finally:
        node.destroy_node()


def test_the_patched_messages_are_the_plain_rclpy_messages(context, monkeypatch):
    patched = run_node(context, 13)
    from robodyn_ros.node import outputs, patched as patched_module

    def big_endian(msg):
        return b'\x01\x00' + serialize_message(msg)[2:]

    monkeypatch.setattr(outputs, 'serialize_message', big_endian)
    monkeypatch.setattr(patched_module, 'serialize_message', big_endian)
    plain = run_node(context, 13)
    monkeypatch.undo()
    for _, attribute, msg_type in PUBLISHERS:
        got, expected = patched[attribute].published, plain[attribute].published
        assert len(got) == len(expected) == TICKS, attribute
        assert all(given for given, _ in got), f'{attribute}: not published as bytes'
        assert not any(given for given, _ in expected), f'{attribute}: not the fallback'
        for k, ((_, data), (_, reference)) in enumerate(zip(got, expected), start=1):
            back = deserialize_message(data, msg_type)
            assert back == deserialize_message(reference, msg_type), (attribute, k)
    check_against_closed_forms(patched)


def check_against_closed_forms(recorders):
    """Check the TF and joint_states of each tick against the odometry and the schedule."""
    odoms = [deserialize_message(d, Odometry) for _, d in recorders['odom'].published]
    tfs = [deserialize_message(d, tf2_msgs.TFMessage) for _, d in recorders['_tf_pub'].published]
    joints = [deserialize_message(d, JointState) for _, d in recorders['joints'].published]
    angle, rates = [0.0, 0.0], (0.0, 0.0)
    mx, my, myaw = PLACED
    moved = 0
    for k, (odom, tf, joint) in enumerate(zip(odoms, tfs, joints), start=1):
        sec, nanosec = divmod(T0 + k * DT_NS, 10 ** 9)
        odom_frame = 'odom' if k < 13 else 'odom_b'
        base, place = tf.transforms
        for t in (base, place, joint):
            assert (t.header.stamp.sec, t.header.stamp.nanosec) == (sec, nanosec)
        assert (base.header.frame_id, base.child_frame_id) == (odom_frame, 'base_footprint')
        assert (place.header.frame_id, place.child_frame_id) == ('map', odom_frame)
        p, q = odom.pose.pose.position, odom.pose.pose.orientation
        assert (base.transform.translation.x, base.transform.translation.y,
                base.transform.translation.z) == (p.x, p.y, 0.0)
        r = base.transform.rotation
        assert (r.x, r.y, r.z, r.w) == (0.0, 0.0, q.z, q.w)
        assert (place.transform.translation.x, place.transform.translation.y) == (mx, my)
        r = place.transform.rotation
        assert (r.x, r.y, r.z, r.w) == (0.0, 0.0, math.sin(myaw / 2), math.cos(myaw / 2))
        if k in SPEEDS:
            rates = SPEEDS[k]
        angle = [angle[0] + rates[0] * DT_NS / 1e9, angle[1] + rates[1] * DT_NS / 1e9]
        assert list(joint.name) == ['wheel_left_joint', 'wheel_right_joint']
        assert list(joint.velocity) == list(rates)
        assert list(joint.position) == pytest.approx(angle, abs=1e-12)
        moved += p.x != 0.0
    assert moved >= TICKS - 1
