"""
cmd_vel's message type on real DDS: followed on ``auto``, held (and the other named) otherwise.

The installed sim_node, a probe publishing on ``cmd_vel``: a Twist publisher drives the node
on ``auto`` (the default); a node held to TwistStamped by a parameter file's
``cmd_vel_stamped: true`` does not move, warns once naming the publisher's node and says so
in diagnostics, and takes TwistStamped; on ``auto`` a publisher switching from Twist to
TwistStamped is followed.
"""

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
import pytest
from rosproc import diagnostic_values, sim_session
import yaml

pytestmark = pytest.mark.dds
PARAMS = {'cmd_vel_timeout': 0.0, 'publish_joint_states': False, 'publish_scan': False}
TAKEN = 'geometry_msgs/msg/TwistStamped'


def _twist(v, w=0.0, stamped=False):
    msg = Twist()
    msg.linear.x, msg.angular.z = v, w
    if not stamped:
        return msg
    out = TwistStamped()  # a zero stamp: taken as now
    out.twist = msg
    return out


def _moving(probe, v, w=0.0):
    """Wait for odom's twist to read (v, w), publishing nothing (the command is held)."""
    probe.wait_for('odom', Odometry, lambda m: abs(m.twist.twist.linear.x - v) < 1e-9 and
                   abs(m.twist.twist.angular.z - w) < 1e-9, timeout=30.0)


def test_a_twist_publisher_drives_auto_and_is_named_by_a_node_held_to_stamped(tmp_path):
    with sim_session(PARAMS) as (proc, probe):
        probe.publish_for('cmd_vel', _twist(0.2), 0.5)
        _moving(probe, 0.2)
        assert 'cmd_vel as Twist (auto)' in proc.output()
    params_file = tmp_path / 'stamped.yaml'  # a parameter file written before cmd_vel_type
    params_file.write_text(yaml.safe_dump(
        {'robodyn_sim': {'ros__parameters': {**PARAMS, 'cmd_vel_stamped': True}}}))
    with sim_session(params_files=[str(params_file)]) as (proc, probe):
        probe.publish_for('cmd_vel', _twist(0.2), 0.2)
        proc.wait_for_output('node /rosproc_probe publishes geometry_msgs/msg/Twist, which is '
                             f'not taken (this node takes {TAKEN}: cmd_vel_type stamped)')
        probe.publish_for('cmd_vel', _twist(0.2), 1.5)  # a look at the publishers later
        assert proc.output().count('node /rosproc_probe publishes') == 1  # warned once
        probe.wait_for('/diagnostics', DiagnosticArray, lambda a: diagnostic_values(a).get(
            'cmd_vel publishers not taken') == '/rosproc_probe (geometry_msgs/msg/Twist)' and
            a.status[0].level == a.status[0].WARN)
        assert all(m.pose.pose.position.x == 0.0 for m in probe.messages['odom'])
        probe.node.destroy_publisher(probe._pubs.pop('cmd_vel'))
        probe.publish_for('cmd_vel', _twist(0.3, stamped=True), 0.5)
        _moving(probe, 0.3)


def test_a_publisher_switching_from_twist_to_twist_stamped_is_followed():
    with sim_session(PARAMS) as (proc, probe):
        probe.publish_for('cmd_vel', _twist(0.2), 0.5)
        _moving(probe, 0.2)
        probe.node.destroy_publisher(probe._pubs.pop('cmd_vel'))
        stamped = _twist(0.1, 0.4, stamped=True)
        probe.publisher('cmd_vel', TwistStamped)
        probe.wait_until(lambda: f'following its publishers, now {TAKEN}' in proc.output(),
                         30.0, 'the node to follow the TwistStamped publisher',
                         detail=proc.output)
        probe.publish_for('cmd_vel', stamped, 0.5)
        _moving(probe, 0.1, 0.4)
        assert 'not taken' not in proc.output()
