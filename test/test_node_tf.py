"""
The odom -> base transform the node publishes itself on /tf (tf2_msgs/TFMessage).

A real tf2_msgs subscriber checks every transform against the odometry of the same tick:
one TransformStamped per tick, the odom message's stamp, frames and pose, under a namespace
(frames prefixed with it) and with an explicit ``tf_frame_prefix``. The /tf publisher offers
tf2_ros's broadcaster QoS and the Jazzy type. Where tf2_msgs does not import, the node says so
in one line and publishes everything else.
"""

import math

from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosproc import deliver, hiding_package, import_optional, sim_session, stamp_nanoseconds

pytestmark = pytest.mark.dds

#: The type hash of tf2_msgs/msg/TFMessage on a ROS 2 Jazzy install.
TFMESSAGE_HASH = 'RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087'
TF_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)


def _drive_and_match(probe, cmd_topic: str, odom_topic: str, ticks: int = 25):
    """Drive an arc; return (odom, transforms) of the ticks both saw, matched by stamp."""
    tf_msgs = import_optional('tf2_msgs.msg', 'tf2_msgs (./robodyn setup builds it)')
    batches = probe.subscribe('/tf', tf_msgs.TFMessage, TF_QOS)
    cmd = Twist()
    cmd.linear.x, cmd.angular.z = 0.4, 0.3
    pub = probe.publisher(cmd_topic, Twist)
    probe.wait_for_subscriber(cmd_topic, Twist)
    pub.publish(cmd)
    deliver(pub)
    probe.clear(odom_topic)
    batches.clear()
    probe.wait_for(odom_topic, Odometry, lambda m: m.pose.pose.position.x > 0.01, count=ticks)
    odoms = list(probe.messages[odom_topic])
    probe.wait_until(lambda: any(stamp_nanoseconds(t.header.stamp)
                                 == stamp_nanoseconds(odoms[-1].header.stamp)
                                 for b in batches for t in b.transforms), 5.0,
                     'the transform of the last odom tick')
    return odoms, [b.transforms for b in batches]


def _assert_tick_by_tick(odoms, batches, frames):
    assert all(len(b) == 1 for b in batches), [len(b) for b in batches]  # one per tick
    tf_by_stamp = {}
    for (tf,) in batches:
        stamp = stamp_nanoseconds(tf.header.stamp)
        assert stamp not in tf_by_stamp, f'two transforms for the tick at {stamp} ns'
        tf_by_stamp[stamp] = tf
    # Every odom tick after the first transform seen has its transform (none missing).
    first = min(tf_by_stamp)
    checked = [o for o in odoms if stamp_nanoseconds(o.header.stamp) >= first]
    assert len(checked) >= 20
    moved = 0
    for odom in checked:
        tf = tf_by_stamp[stamp_nanoseconds(odom.header.stamp)]
        assert (tf.header.frame_id, tf.child_frame_id) == frames
        assert (odom.header.frame_id, odom.child_frame_id) == frames
        p, q = odom.pose.pose.position, odom.pose.pose.orientation
        t, r = tf.transform.translation, tf.transform.rotation
        assert (t.x, t.y, t.z) == (p.x, p.y, p.z)
        assert (r.x, r.y, r.z, r.w) == (q.x, q.y, q.z, q.w)
        assert math.isclose(r.x ** 2 + r.y ** 2 + r.z ** 2 + r.w ** 2, 1.0, rel_tol=1e-12)
        moved += p.x > 0.01
    assert moved >= 20


def test_tf_matches_odom_tick_by_tick_under_a_namespace():
    params = {'model': 'unicycle', 'enable_odom_tf': True}
    with sim_session(params, ros_extra=['-r', '__ns:=/robot7'],
                     ready_topic='/robot7/odom') as (proc, probe):
        odoms, batches = _drive_and_match(probe, '/robot7/cmd_vel', '/robot7/odom')
        _assert_tick_by_tick(odoms, batches, ('robot7/odom', 'robot7/base_link'))
        infos = probe.node.get_publishers_info_by_topic('/tf')
        assert [i.node_name for i in infos] == ['robodyn_sim']
        assert infos[0].node_namespace == '/robot7'
        assert str(infos[0].topic_type_hash) == TFMESSAGE_HASH
        assert infos[0].qos_profile.reliability == ReliabilityPolicy.RELIABLE
        assert infos[0].qos_profile.durability == DurabilityPolicy.VOLATILE
        assert 'not importable' not in proc.output()


def test_tf_with_an_explicit_frame_prefix_and_a_namespace():
    params = {'model': 'bicycle', 'tf_frame_prefix': 'car1', 'base_frame_id': 'base_footprint'}
    with sim_session(params, ros_extra=['-r', '__ns:=/fleet'],
                     ready_topic='/fleet/odom') as (_proc, probe):
        odoms, batches = _drive_and_match(probe, '/fleet/cmd_vel', '/fleet/odom')
        _assert_tick_by_tick(odoms, batches, ('car1/odom', 'car1/base_footprint'))


def test_enable_odom_tf_false_publishes_no_tf():
    with sim_session({'model': 'unicycle', 'enable_odom_tf': False}) as (_proc, probe):
        probe.wait_for('odom', Odometry, count=5)
        assert probe.node.get_publishers_info_by_topic('/tf') == []


def test_without_tf2_msgs_one_line_and_everything_else_runs(tmp_path):
    env = hiding_package(tmp_path, 'tf2_msgs')
    with sim_session({'model': 'unicycle'}, env=env) as (proc, probe):
        probe.wait_for('odom', Odometry, count=5)
        assert probe.node.get_publishers_info_by_topic('/tf') == []
        assert proc.output().count('tf2_msgs is not importable') == 1, proc.output()
        assert proc.stop() == 0, proc.output()
