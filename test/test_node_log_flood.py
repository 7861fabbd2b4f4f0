"""
Floods of teleports and resets: one log line per 2 s per kind, every reset call answered.

A probe sends 500 ``initialpose`` messages and 500 ``~/reset`` calls (a keep-all client, all in
flight at once) as fast as it can; the node must log at most one line per kind per 2 s plus
the first (with the count of those it did not log), end at the last pose sent, and answer
every call (its request queue keeps them all). benchmarks/bench_floods.py measures the rates.
"""

import time

from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
import pytest
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosproc import sim_session
from std_srvs.srv import Trigger

pytestmark = pytest.mark.dds

COUNT = 500
PERIOD = 2.0  # [s] the node's log throttle


def _pose(x):
    msg = PoseWithCovarianceStamped()
    msg.header.frame_id = 'odom'
    msg.pose.pose.position.x = x
    msg.pose.pose.orientation.w = 1.0
    return msg


def _allowed_lines(seconds):
    return 1 + int(seconds / PERIOD) + 1


def test_teleport_and_reset_floods_are_throttled_and_answered():
    params = {'model': 'unicycle', 'enable_odom_tf': False, 'publish_joint_states': False}
    with sim_session(params) as (proc, probe):
        pub = probe.publisher('initialpose', PoseWithCovarianceStamped)
        probe.wait_for_subscriber('initialpose', PoseWithCovarianceStamped)
        probe.sync_readers()
        start = time.monotonic()
        for k in range(1, COUNT + 1):
            pub.publish(_pose(0.01 * k))
        odoms = probe.subscribe('odom', Odometry)
        probe.wait_until(lambda: any(m.pose.pose.position.x == 0.01 * COUNT for m in odoms),
                         10.0, 'the last teleport')
        teleport_seconds = time.monotonic() - start

        qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
        client = probe.node.create_client(Trigger, '/robodyn_sim/reset', qos_profile=qos)
        probe.wait_until(client.service_is_ready, 10.0, 'the reset service')
        start = time.monotonic()
        futures = [client.call_async(Trigger.Request()) for _ in range(COUNT)]
        probe.wait_until(lambda: all(f.done() for f in futures), 30.0, 'every reset answer')
        reset_seconds = time.monotonic() - start
        assert all(f.result().success for f in futures)
        out = proc.output()
    teleport_lines = out.count('teleported to')
    reset_lines = out.count('reset to')
    assert 1 <= teleport_lines <= _allowed_lines(teleport_seconds), out
    assert 1 <= reset_lines <= _allowed_lines(reset_seconds), out
    if teleport_lines > 1:
        assert 'more teleports in the' in out
