"""
A stalled sim_node catches up: after a real SIGSTOP / SIGCONT the odometry stays on the model.

The node (unicycle, 50 Hz, timeout off) drives a constant (v, w); the test stops the process
for 3 s and continues it. Independent truth: the unicycle's exact arc, x' = x + v/w (sin(th +
w T) - sin th), y' = y - v/w (cos(th + w T) - cos th), th' = th + w T between ANY two published
odometry messages, T the difference of their stamps; so also across the stall (the missed
ticks are stepped unpublished). The skipped publishes are counted, one warning is logged and
the diagnostics say WARN for the window of the stall, then OK again.
"""

import math
import signal

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
import pytest
from rosproc import diagnostic_values, sim_session, stamp_nanoseconds

pytestmark = pytest.mark.dds

RATE = 50.0
V, W = 0.2, 0.5
STALL_S = 3.0


def yaw_of(q):
    """Heading of a planar quaternion (z, w only)."""
    return 2.0 * math.atan2(q.z, q.w)


def arc_error(a, b):
    """Return (position error [m], heading error [rad]) of b against the arc from a."""
    T = (stamp_nanoseconds(b.header.stamp) - stamp_nanoseconds(a.header.stamp)) * 1e-9
    pa, pb = a.pose.pose, b.pose.pose
    th = yaw_of(pa.orientation)
    x = pa.position.x + V / W * (math.sin(th + W * T) - math.sin(th))
    y = pa.position.y - V / W * (math.cos(th + W * T) - math.cos(th))
    dth = yaw_of(pb.orientation) - (th + W * T)
    return math.hypot(pb.position.x - x, pb.position.y - y), \
        abs(math.atan2(math.sin(dth), math.cos(dth)))


def test_sigstop_stall_is_caught_up_on_the_arc():
    params = {'model': 'unicycle', 'publish_rate': RATE, 'cmd_vel_timeout': 0.0,
              'publish_joint_states': False, 'enable_odom_tf': False}
    with sim_session(params) as (proc, probe):
        probe.wait_for_subscriber('cmd_vel', Twist)
        cmd = Twist()
        cmd.linear.x, cmd.angular.z = V, W
        probe.publish_for('cmd_vel', cmd, duration=0.2)
        moving = probe.wait_for('odom', Odometry, lambda m: m.twist.twist.linear.x == V,
                                count=10)
        diags = probe.subscribe('diagnostics', DiagnosticArray)
        probe.wait_until(lambda: len(diags) >= 2, 5.0, 'two diagnostics messages')
        skipped_before = int(diagnostic_values(diags[-1])['skipped ticks'])
        last_before = stamp_nanoseconds(probe.messages['odom'][-1].header.stamp)
        proc.proc.send_signal(signal.SIGSTOP)
        try:
            probe.spin_for(STALL_S)
        finally:
            proc.proc.send_signal(signal.SIGCONT)
        resumed = len(diags)  # the node was stopped: what follows was published after it
        after = probe.wait_for('odom', Odometry,
                               lambda m: stamp_nanoseconds(m.header.stamp) > last_before,
                               count=50, timeout=10.0)
        n_diag = len(diags)
        probe.wait_until(lambda: len(diags) >= n_diag + 3, 10.0, 'diagnostics after the stall')
        out = proc.output()
    odoms = [m for m in probe.messages['odom']
             if stamp_nanoseconds(m.header.stamp) >= stamp_nanoseconds(moving[0].header.stamp)]
    gaps = [(stamp_nanoseconds(b.header.stamp) - stamp_nanoseconds(a.header.stamp)) * 1e-9
            for a, b in zip(odoms, odoms[1:])]
    assert max(gaps) > 0.8 * STALL_S  # the stall is in the stream
    errors = [arc_error(a, b) for a, b in zip(odoms, odoms[1:])]
    worst = max(e[0] for e in errors)
    print(f'pairwise arc error over {len(errors)} pairs, stall gap {max(gaps):.3f} s: '
          f'{worst:.3e} m, {max(e[1] for e in errors):.3e} rad')
    assert worst <= 1e-9
    assert max(e[1] for e in errors) <= 1e-9
    # The first message after the stall against one well before it, on the same arc too.
    assert arc_error(odoms[0], after[0])[0] <= 1e-9
    values = [diagnostic_values(d) for d in diags]
    skipped = int(values[-1]['skipped ticks']) - skipped_before
    assert skipped >= 0.8 * STALL_S * RATE
    levels = [d.status[0].level for d in diags[resumed:]]
    assert DiagnosticStatus.WARN in levels and levels[-1] == DiagnosticStatus.OK, levels
    assert out.count('the tick thread was') == 1, out
