"""
sim_node over real DDS, unicycle from config/unicycle.yaml: Twist in, odom / pose out.

One node process for the module (the installed executable); every test starts with ~/reset.
Expected poses are the unicycle's closed-form arc (closed_forms.assert_on_arc, not the core's
code), evaluated at the tick count read from the stamps. The rules themselves (timeout and a
live timeout change, limits, refusals, reset) are the tick engine's and tested in-process in
test_core_engine.py and test_node_commands.py; these tests prove the node wires them to DDS.
"""

import math
import pathlib
import time

from closed_forms import arc, assert_on_arc, yaw_of
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry
import pytest
from rosproc import deliver, diagnostic_values, sim_session, stamp_nanoseconds
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

pytestmark = pytest.mark.dds

REPO = pathlib.Path(__file__).resolve().parent.parent
RATE = 50.0  # [Hz]
DT_NS = 20_000_000
X0 = (1.0, -2.0, 0.5)  # initial pose [m, m, rad]
TIMEOUT = 0.5  # [s]
POSE_COV = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6]
TWIST_COV = [0.01, 0.02, 0.03, 0.04, 0.05, 0.06]
V_MAX, W_MAX = 0.75, 1.0  # unicycle.yaml limits
DEADLINE = 30.0  # [s] to wait for an event that must come (returns as soon as it does)


def twist(v, w, **extra):
    """Build a Twist; extra sets other fields, e.g. linear_y=nan."""
    msg = Twist()
    msg.linear.x = float(v)
    msg.angular.z = float(w)
    for key, value in extra.items():
        part, axis = key.split('_')
        setattr(getattr(msg, part), axis, float(value))
    return msg


@pytest.fixture(scope='module')
def sim():
    """Run the node once for the module."""
    params = {
        'initial_pose.x': X0[0], 'initial_pose.y': X0[1], 'initial_pose.yaw': X0[2],
        'cmd_vel_timeout': TIMEOUT, 'base_frame_id': 'base_footprint',
        'pose_covariance_diagonal': POSE_COV, 'twist_covariance_diagonal': TWIST_COV,
    }
    with sim_session(params, params_files=[str(REPO / 'config' / 'unicycle.yaml')]) as session:
        yield session


@pytest.fixture
def probe(sim):
    """Reset the robot and forget earlier messages."""
    _, probe = sim
    resp = probe.call(Trigger, '/robodyn_sim/reset', Trigger.Request())
    t_reset = time.time_ns()
    assert resp.success
    for topic, kind in (('odom', Odometry), ('pose', PoseStamped),
                        ('cmd_vel_applied', TwistStamped),
                        ('cmd_input_applied', Float64MultiArray),
                        ('diagnostics', DiagnosticArray)):
        probe.subscribe(topic, kind)
    probe.wait_for_subscriber('cmd_vel', Twist)
    wait_after_reset(probe, t_reset)
    probe.clear()
    return probe


def wait_after_reset(probe, t_reset):
    """Wait for an odom stamped after t_reset [ns]: every older one has then arrived."""
    probe.wait_for('odom', Odometry, lambda m: stamp_nanoseconds(m.header.stamp) > t_reset)


def moving_segment(odoms, v, w):
    """Return (first stamp [ns], messages) of the ticks that applied (v, w)."""
    seg = [m for m in odoms if m.twist.twist.linear.x == v and m.twist.twist.angular.z == w]
    assert len(seg) >= 10, f'only {len(seg)} ticks applied ({v}, {w})'
    stamps = [stamp_nanoseconds(m.header.stamp) for m in seg]
    assert all(b - a == DT_NS for a, b in zip(stamps, stamps[1:])), 'ticks not contiguous'
    return stamps[0], seg


def drive_until_timeout_stop(probe, v, w, duration):
    """
    Send (v, w) for ``duration`` s, then wait for the timeout's zero-twist tick.

    Every tick before it has then arrived (one writer delivers in order), so a check of the
    moving ticks sees them all however late the probe's reader runs.
    """
    probe.publish_for('cmd_vel', twist(v, w), duration=duration)
    t_last_sent = time.time_ns()
    wait_for_stop(probe, t_last_sent)
    return t_last_sent


def wait_for_stop(probe, after_ns):
    """Wait for an odom at rest stamped after ``after_ns`` (the last command's timeout)."""
    odoms = probe.messages['odom']
    probe.wait_until(lambda: any(m.twist.twist.linear.x == 0.0 and
                                 stamp_nanoseconds(m.header.stamp) > after_ns
                                 for m in odoms), DEADLINE, 'the timeout stop')


def test_twist_follows_exact_arc_then_times_out(probe):
    v, w = 0.5, 0.8
    # After the last command the robot must stop: wait for a zero-twist tick, then a few more.
    t_last_sent = drive_until_timeout_stop(probe, v, w, 1.2)
    odoms = probe.messages['odom']
    probe.wait_for('odom', Odometry, count=len(odoms) + 5)
    t_first, seg = moving_segment(odoms, v, w)
    assert len(seg) >= 40
    assert_on_arc(seg, t_first, X0, v, w, RATE)
    # Pose topic, cmd_vel_applied and cmd_input_applied carry the same tick's pose, applied body
    # twist and applied input.
    by_stamp = {stamp_nanoseconds(m.header.stamp): m for m in seg}
    poses = [p for p in probe.messages['pose'] if stamp_nanoseconds(p.header.stamp) in by_stamp]
    assert len(poses) >= len(seg) - 2
    for p in poses:
        assert p.header.frame_id == 'odom'
        assert p.pose == by_stamp[stamp_nanoseconds(p.header.stamp)].pose.pose
    applied = [a for a in probe.messages['cmd_vel_applied']
               if stamp_nanoseconds(a.header.stamp) in by_stamp]
    assert len(applied) >= len(seg) - 2
    for a in applied:  # the body twist only (its type's meaning), nothing else
        assert (a.twist.linear.x, a.twist.linear.y, a.twist.angular.z) == (v, 0.0, w)
        assert (a.twist.linear.z, a.twist.angular.x, a.twist.angular.y) == (0.0, 0.0, 0.0)
        assert a.header.frame_id == 'base_footprint'
    # [stamp_sec, stamp_nanosec, reset_epoch, u...], the entries named in the layout.
    inputs = [m for m in probe.messages['cmd_input_applied']
              if int(m.data[0]) * 10**9 + int(m.data[1]) in by_stamp]
    assert len(inputs) >= len(seg) - 2
    for m in inputs:
        assert [(d.label, d.size, d.stride) for d in m.layout.dim] == [
            ('stamp_sec,stamp_nanosec,reset_epoch,v,omega', 5, 5)]
        assert list(m.data[3:]) == [v, w]  # raw input u = (v, omega)
        # The fixture's ~/reset counted, the epoch constant since.
        assert m.data[2] == inputs[0].data[2] >= 1.0 and m.data[2].is_integer()
    # Timeout: the first stopped tick is at least cmd_vel_timeout after the last command sent;
    # from then on the pose does not move and the twist is zero.
    stopped = [m for m in odoms if stamp_nanoseconds(m.header.stamp) > t_first and
               m.twist.twist.linear.x == 0.0]
    assert stopped, 'robot never stopped'
    assert stamp_nanoseconds(stopped[0].header.stamp) >= t_last_sent + TIMEOUT * 1e9
    rest = stopped[0].pose.pose
    for m in stopped:
        assert m.pose.pose == rest
        assert m.twist.twist.angular.z == 0.0
    last_moving = seg[-1].pose.pose
    assert rest == last_moving  # the stopping tick applied zero input
    probe.wait_for('diagnostics', DiagnosticArray,
                   lambda d: int(diagnostic_values(d)['timeouts']) >= 1, DEADLINE)


def test_limits_clip_and_count(probe):
    v, w = 2.0, -3.0  # beyond |v| <= 0.75, |w| <= 1.0
    drive_until_timeout_stop(probe, v, w, 0.6)
    t_first, seg = moving_segment(probe.messages['odom'], V_MAX, -W_MAX)
    assert_on_arc(seg, t_first, X0, V_MAX, -W_MAX, RATE)
    applied = [tuple(m.data[3:]) for m in probe.messages['cmd_input_applied']]
    assert any(u == (V_MAX, -W_MAX) for u in applied)
    assert all(abs(u[0]) <= V_MAX and abs(u[1]) <= W_MAX for u in applied)
    diag = probe.wait_for('diagnostics', DiagnosticArray,
                          lambda d: int(diagnostic_values(d)['commands clipped']) > 0,
                          DEADLINE)
    assert int(diagnostic_values(diag[-1])['ticks limited']) > 0


def test_reset_and_initialpose(probe):
    probe.publish_for('cmd_vel', twist(0.4, 0.3), duration=0.3)
    resp = probe.call(Trigger, '/robodyn_sim/reset', Trigger.Request())
    t_reset = time.time_ns()
    assert resp.success
    first = probe.wait_for('odom', Odometry,
                           lambda m: stamp_nanoseconds(m.header.stamp) > t_reset)[0]
    p = first.pose.pose
    assert (p.position.x, p.position.y) == pytest.approx(X0[:2], abs=1e-12)
    assert yaw_of(p.orientation) == pytest.approx(X0[2], abs=1e-12)
    assert first.twist.twist.linear.x == 0.0  # at rest: the held command was dropped
    # Bad poses are rejected: NaN position, zero quaternion, NaN covariance.
    bad = []
    for field in ('position', 'orientation', 'covariance'):
        msg = PoseWithCovarianceStamped()
        msg.pose.pose.orientation.w = 1.0
        if field == 'position':
            msg.pose.pose.position.x = math.nan
        elif field == 'orientation':
            msg.pose.pose.orientation.w = 0.0
        else:
            msg.pose.covariance[0] = math.inf
        bad.append(msg)
    t_bad = time.time_ns()
    for msg in bad:
        probe.publish('initialpose', msg)
    probe.wait_for('odom', Odometry, lambda m: stamp_nanoseconds(m.header.stamp) > t_bad + 2e8)
    for m in [m for m in probe.messages['odom'] if stamp_nanoseconds(m.header.stamp) > t_reset]:
        assert (m.pose.pose.position.x, m.pose.pose.position.y) == pytest.approx(X0[:2],
                                                                                 abs=1e-12)
    # Teleport (RViz 2D Pose Estimate) while a command is held (the timeout disabled, so it
    # would hold forever): the robot is then at rest at the target until a new command.
    target = (3.0, 4.0, -1.2)
    msg = PoseWithCovarianceStamped()
    msg.header.frame_id = 'odom'
    msg.pose.pose.position.x, msg.pose.pose.position.y = target[:2]
    msg.pose.pose.orientation.z = math.sin(target[2] / 2)
    msg.pose.pose.orientation.w = math.cos(target[2] / 2)
    assert all(r.successful for r in probe.set_parameters({'cmd_vel_timeout': 0.0}))
    try:
        pub = probe.publisher('cmd_vel', Twist)
        pub.publish(twist(0.4, 0.3))  # one command: none is in flight once it has been applied
        deliver(pub)
        probe.wait_for('odom', Odometry, lambda m: m.twist.twist.linear.x == 0.4)
        probe.publish('initialpose', msg)
        odoms = probe.messages['odom']
        probe.wait_until(lambda: any(abs(m.pose.pose.position.x - 3.0) < 1e-12 for m in odoms),
                         DEADLINE, 'the teleport')
        t_pose = next(stamp_nanoseconds(m.header.stamp) for m in odoms
                      if abs(m.pose.pose.position.x - 3.0) < 1e-12)
        after = probe.wait_for('odom', Odometry,
                               lambda m: stamp_nanoseconds(m.header.stamp) >= t_pose, count=10)
        for m in after:
            p = m.pose.pose
            assert (p.position.x, p.position.y) == pytest.approx(target[:2], abs=1e-12)
            assert yaw_of(p.orientation) == pytest.approx(target[2], abs=1e-12)
            assert (m.twist.twist.linear.x, m.twist.twist.angular.z) == (0.0, 0.0)
    finally:
        probe.set_parameters({'cmd_vel_timeout': TIMEOUT})
    probe.clear()
    v, w = 0.3, -0.6
    drive_until_timeout_stop(probe, v, w, 0.5)
    t_first, seg = moving_segment(probe.messages['odom'], v, w)
    assert_on_arc(seg, t_first, target, v, w, RATE)


def test_frames_covariance_diagnostics(sim, probe):
    proc, _ = sim
    odom = probe.wait_for('odom', Odometry)[-1]
    assert odom.header.frame_id == 'odom'
    assert odom.child_frame_id == 'base_footprint'
    for cov, diag in ((odom.pose.covariance, POSE_COV), (odom.twist.covariance, TWIST_COV)):
        expected = [0.0] * 36
        for i, value in enumerate(diag):
            expected[7 * i] = value
        assert list(cov) == expected
    diag = probe.wait_for('diagnostics', DiagnosticArray, timeout=DEADLINE)[-1]
    values = diagnostic_values(diag)
    for key in ('commands accepted', 'commands rejected', 'commands clipped', 'timeouts',
                'steps', 'achieved rate [Hz]'):
        assert key in values
    assert int(values['steps']) > 0
    try:
        import tf2_msgs  # noqa: F401
    except ImportError:
        assert proc.output().count('tf2_msgs is not importable') == 1
    else:
        assert 'not importable' not in proc.output()


def test_live_parameters_take_effect_or_are_refused(probe):
    results = probe.set_parameters({'linear.x.max_velocity': 0.3,
                                    'pose_covariance_diagonal': [1.0] * 6})
    assert all(r.successful for r in results)
    try:
        probe.clear()
        drive_until_timeout_stop(probe, 0.5, 0.0, 0.4)
        t_first, seg = moving_segment(probe.messages['odom'], 0.3, 0.0)
        assert_on_arc(seg, t_first, X0, 0.3, 0.0, RATE)
        assert seg[-1].pose.covariance[0] == 1.0
        refused = {
            'linear.x.min_velocity': 0.5,     # above max_velocity (0.3)
            'wheel_radius': -0.1,             # negative radius
            'cmd_vel_timeout': -1.0,
            'linear.x.max_acceleration': 0.0,  # rate 0
            'model': 'diff_drive',            # read-only
            'steering_input': 'sideways',
            'pose_covariance_diagonal': [1.0, 2.0],
        }
        for name, value in refused.items():
            (result,) = probe.set_parameters({name: value})
            assert not result.successful, name
            assert result.reason
        values = probe.get_parameters(['linear.x.min_velocity', 'wheel_radius',
                                       'cmd_vel_timeout', 'model', 'steering_input'])
        assert math.isnan(values[0])
        assert values[1:] == [0.033, TIMEOUT, 'unicycle', 'yaw_rate']
        # An atomic request with one bad value changes nothing.
        result = probe.set_parameters_atomically({'angular.z.max_velocity': 0.1,
                                                  'wheel_radius': -1.0})
        assert not result.successful
        assert probe.get_parameters(['angular.z.max_velocity']) == [W_MAX]
        # Whole numbers for doubles, as `ros2 param set` sends them, are taken as doubles.
        results = probe.set_parameters({'wheel_radius': 1, 'twist_covariance_diagonal':
                                        [0, 0, 0, 0, 0, 1]})
        assert all(r.successful for r in results), [r.reason for r in results]
        assert probe.get_parameters(['wheel_radius', 'twist_covariance_diagonal']) == [
            1.0, [0.0, 0.0, 0.0, 0.0, 0.0, 1.0]]
        assert isinstance(probe.get_parameters(['wheel_radius'])[0], float)
        probe.set_parameters({'wheel_radius': 0.033, 'twist_covariance_diagonal': TWIST_COV})
    finally:
        probe.set_parameters({'linear.x.max_velocity': V_MAX,
                              'pose_covariance_diagonal': POSE_COV})


def test_live_noise(probe):
    results = probe.set_parameters({'process_noise_std': [0.05, 0.05, 0.05]})
    assert all(r.successful for r in results)
    try:
        v, w = 0.4, 0.0
        drive_until_timeout_stop(probe, v, w, 0.5)
        moving = [m for m in probe.messages['odom'] if m.twist.twist.linear.x == v]
        assert len(moving) >= 15
        t_first = stamp_nanoseconds(moving[0].header.stamp)
        # With noise the pose leaves the noise-free arc (by far more than round-off).
        off = []
        for m in moving:
            n = (stamp_nanoseconds(m.header.stamp) - t_first) // DT_NS + 1
            ex, ey, _ = arc(X0, v, w, n / RATE)
            p = m.pose.pose.position
            assert math.isfinite(p.x) and math.isfinite(p.y)
            off.append(math.hypot(p.x - ex, p.y - ey))
        assert max(off) > 1e-4
    finally:
        probe.set_parameters({'process_noise_std': [0.0, 0.0, 0.0]})


def test_live_use_sim_time_is_refused_on_the_wall_clock(probe):
    (result,) = probe.set_parameters({'use_sim_time': True})
    assert not result.successful
    assert 'wall clock' in result.reason and 'restart' in result.reason
    assert probe.get_parameters(['use_sim_time']) == [False]
    # The node keeps ticking on the wall clock: odom stamped after now arrives.
    t_refused = time.time_ns()
    wait_after_reset(probe, t_refused)


def test_publish_pose_false_stops_pose_while_odom_continues(probe):
    poses = probe.messages['pose']
    probe.wait_for('pose', PoseStamped)
    (result,) = probe.set_parameters({'publish_pose': False})
    try:
        assert result.successful, result.reason
        t_set = time.time_ns()
        after = probe.wait_for('odom', Odometry,
                               lambda m: stamp_nanoseconds(m.header.stamp) > t_set, count=10)
        t_first = stamp_nanoseconds(after[0].header.stamp)
        late = [m for m in poses if stamp_nanoseconds(m.header.stamp) >= t_first]
        assert not late, f'{len(late)} pose message(s) after publish_pose: false'
    finally:
        (result,) = probe.set_parameters({'publish_pose': True})
    assert result.successful, result.reason
    t_restored = time.time_ns()
    probe.wait_for('pose', PoseStamped, lambda m: stamp_nanoseconds(m.header.stamp) > t_restored)
