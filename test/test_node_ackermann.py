"""
Ackermann input for the bicycle (``command_type: ackermann``), over real DDS.

``ackermann_cmd`` (ackermann_msgs/AckermannDriveStamped): ``drive.speed`` is v and
``drive.steering_angle`` is phi. The kinematic bicycle (rear-axle reference) under constant
(v, phi) turns at w = v tan(phi) / L on a circle of radius L / tan(phi):

    x(t) = x0 + v / w (sin(th0 + w t) - sin th0),  y(t) = y0 - v / w (cos(th0 + w t) - cos th0)

Each odometry tick must lie on that arc; commands beyond the limits are clipped to them; NaN,
absurd (beyond the sanity bound) and stale stamped commands are rejected and counted; the
command times out like cmd_vel.
"""

import math

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
import pytest
from rclpy.duration import Duration
from rosproc import (
    allocate_domain, deliver, diagnostic_values, exe_path, hiding_package, import_optional,
    RosProcess, sim_session, stamp_nanoseconds)

pytestmark = pytest.mark.dds

RATE = 50.0  # [Hz]
DT_NS = int(1e9 / RATE)
DEADLINE = 30.0  # [s] to wait for an event that must come (returns as soon as it does)
L = 0.5  # [m] wheelbase
V_MAX, PHI_MAX = 1.0, 0.5  # [m/s], [rad]
PARAMS = {'model': 'bicycle', 'command_type': 'ackermann', 'publish_rate': RATE,
          'wheelbase': L, 'linear.x.max_velocity': V_MAX, 'linear.x.min_velocity': -V_MAX,
          'max_steering_angle': PHI_MAX, 'linear.x.max_acceleration': float('nan'),
          'max_steering_rate': float('nan'), 'cmd_vel_timeout': 0.5}


def bicycle_arc(start, v, phi, t):
    """Return the closed form above: the pose after t [s] at constant (v, phi) from ``start``."""
    x, y, th = start
    w = v * math.tan(phi) / L
    if w == 0.0:
        return x + v * t * math.cos(th), y + v * t * math.sin(th), th
    return (x + v / w * (math.sin(th + w * t) - math.sin(th)),
            y - v / w * (math.cos(th + w * t) - math.cos(th)), th + w * t)


def yaw(q):
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def pose_of(odom):
    p = odom.pose.pose
    return p.position.x, p.position.y, yaw(p.orientation)


def ackermann(msgs, speed, steering, stamp=None):
    cmd = msgs.AckermannDriveStamped()
    cmd.drive.speed, cmd.drive.steering_angle = speed, steering
    if stamp is not None:
        cmd.header.stamp = stamp
    return cmd


def assert_on_bicycle_arc(odoms, v, phi, min_ticks=15):
    """Check that the ticks applying (v, phi) lie on the arc from the pose of the tick before."""
    w = v * math.tan(phi) / L
    index = [i for i, m in enumerate(odoms) if m.twist.twist.linear.x == v
             and m.twist.twist.angular.z == pytest.approx(w, abs=1e-12)]
    assert len(index) >= min_ticks, f'only {len(index)} ticks applied ({v}, {phi})'
    assert index == list(range(index[0], index[0] + len(index))), 'ticks not contiguous'
    assert index[0] > 0
    start, t0 = pose_of(odoms[index[0] - 1]), stamp_nanoseconds(odoms[index[0] - 1].header.stamp)
    for m in (odoms[i] for i in index):
        n = (stamp_nanoseconds(m.header.stamp) - t0) // DT_NS
        ex, ey, eth = bicycle_arc(start, v, phi, n / RATE)
        x, y, th = pose_of(m)
        assert (x, y) == (pytest.approx(ex, abs=1e-9), pytest.approx(ey, abs=1e-9))
        assert math.remainder(th - eth, 2.0 * math.pi) == pytest.approx(0.0, abs=1e-9)
    return index


def rejected(probe):
    """Return the node's 'commands rejected' count from a diagnostics message sent after now."""
    probe.subscribe('diagnostics', DiagnosticArray)
    probe.clear('diagnostics')
    diag = probe.wait_for('diagnostics', DiagnosticArray, timeout=DEADLINE)[-1]
    return int(diagnostic_values(diag)['commands rejected'])


def test_ackermann_arcs_limits_rejections_and_timeout():
    msgs = import_optional('ackermann_msgs.msg', 'ackermann_msgs (./robodyn setup builds it)')
    with sim_session(PARAMS) as (proc, probe):
        assert 'ackermann_cmd as AckermannDriveStamped' in proc.output()
        probe.wait_for_subscriber('ackermann_cmd', msgs.AckermannDriveStamped)
        odoms = probe.subscribe('odom', Odometry)

        # An arc to the left, then one clipped to the limits (v 3 -> 1, phi -0.9 -> -0.5).
        for (speed, steering), applied in (((0.5, 0.25), (0.5, 0.25)),
                                           ((3.0, -0.9), (V_MAX, -PHI_MAX))):
            n0 = len(odoms) - 1  # from the last tick before the command
            probe.publish_for('ackermann_cmd', ackermann(msgs, speed, steering), 0.5)
            t_sent = probe.node.get_clock().now().nanoseconds
            # Every tick up to one stamped after the last command has then arrived.
            probe.wait_until(lambda: any(stamp_nanoseconds(m.header.stamp) > t_sent
                                         for m in odoms), DEADLINE, 'the ticks of the command')
            assert_on_bicycle_arc(odoms[n0:], *applied)

        # NaN in any field, or a speed beyond the sanity bound, is rejected and counted; the
        # held command goes on untouched.
        before = rejected(probe)
        bad = ackermann(msgs, 0.5, 0.25)
        bad.drive.jerk = float('nan')
        n0 = len(odoms) - 1
        pub = probe.publisher('ackermann_cmd', msgs.AckermannDriveStamped)
        probe.publish_for('ackermann_cmd', ackermann(msgs, 0.5, 0.25), 0.3)
        pub.publish(bad)
        deliver(pub)
        probe.publish_for('ackermann_cmd', ackermann(msgs, 0.5, 0.25), 0.2)
        pub.publish(ackermann(msgs, 1e7, 0.25))  # beyond the engine's sanity bound (1e6)
        deliver(pub)
        probe.publish_for('ackermann_cmd', ackermann(msgs, 0.5, 0.25), 0.2)
        t_last = probe.node.get_clock().now().nanoseconds  # the last command sent
        assert rejected(probe) == before + 2
        assert_on_bicycle_arc(odoms[n0:], 0.5, 0.25, min_ticks=25)

        # Silence: after cmd_vel_timeout (0.5 s) the robot stops.
        probe.wait_until(lambda: any(m.twist.twist.linear.x == 0.0
                                     and stamp_nanoseconds(m.header.stamp) > t_last
                                     for m in odoms), DEADLINE, 'the timeout stop')
        stop = next(m for m in odoms if m.twist.twist.linear.x == 0.0
                    and stamp_nanoseconds(m.header.stamp) > t_last)
        # Not before the timeout (minus the tick that took the last command, at most dt late).
        assert stamp_nanoseconds(stop.header.stamp) - t_last >= 0.5e9 - DT_NS

        # A stamped command older than the timeout is dropped (rejected, counted).
        before = rejected(probe)
        old = probe.node.get_clock().now() - Duration(seconds=2.0)
        odoms.clear()
        pub.publish(ackermann(msgs, 0.5, 0.25, old.to_msg()))
        deliver(pub)
        assert rejected(probe) == before + 1
        assert all(m.twist.twist.linear.x == 0.0 for m in odoms)


@pytest.mark.parametrize('params, reason', [
    ({'model': 'unicycle', 'command_type': 'ackermann'}, "'ackermann' needs model 'bicycle'"),
    ({'model': 'bicycle', 'command_type': 'teleport'}, 'command_type'),
])
def test_bad_command_type_exits_2_with_one_line(params, reason):
    with allocate_domain() as lease, RosProcess(lease.domain_id, params=params) as proc:
        assert proc.wait(30.0) == 2, proc.output()
        assert reason in proc.output()
        assert 'Traceback' not in proc.output()


def test_drive_type_ackermann_drives_the_arc():
    """`drive --type ackermann` sends stamped AckermannDriveStamped on ackermann_cmd."""
    import_optional('ackermann_msgs.msg', 'ackermann_msgs (./robodyn setup builds it)')
    with sim_session(PARAMS) as (_proc, probe):
        odoms = probe.subscribe('odom', Odometry)
        n0 = len(odoms) - 1
        with RosProcess(probe.context.get_domain_id(), exe_path('drive'), args=[
                '--type', 'ackermann', '--profile', 'constant', '--linear', '0.5',
                '--angular', '0.25', '--rate', '50', '--duration', '2.5']) as drive:
            assert drive.wait(30.0) == 0, drive.output()
            assert 'on /ackermann_cmd' in drive.output()
        # The probe did not spin while drive ran: take every tick up to now before checking.
        t_end = probe.node.get_clock().now().nanoseconds
        probe.wait_until(lambda: stamp_nanoseconds(odoms[-1].header.stamp) > t_end, 20.0,
                         'the odometry of the whole drive run')
        assert_on_bicycle_arc(odoms[n0:], 0.5, 0.25, min_ticks=75)  # of about 125


def test_without_ackermann_msgs_the_ackermann_command_type_exits_2(tmp_path):
    env = hiding_package(tmp_path, 'ackermann_msgs')
    with allocate_domain() as lease, RosProcess(
            lease.domain_id, params={'model': 'bicycle', 'command_type': 'ackermann'},
            env=env) as proc:
        assert proc.wait(30.0) == 2, proc.output()
        lines = [line for line in proc.output().splitlines() if 'ackermann_msgs' in line]
        assert len(lines) == 1 and 'not importable' in lines[0], proc.output()
        assert 'Traceback' not in proc.output()
