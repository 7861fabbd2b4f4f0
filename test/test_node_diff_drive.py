"""
sim_node over real DDS, differential drive in a namespace: TwistStamped and wheel speeds in.

One node process for the module, started as ``/robot1/robodyn_sim`` with ``cmd_vel_stamped``;
frames get the namespace as prefix. Expected poses come from the wheel kinematics and the
unicycle arc written out here (v = r (w_r + w_l) / 2, omega = r (w_r - w_l) / L).
"""

import math
import time

from closed_forms import arc, yaw_of
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
import pytest
from rosproc import diagnostic_values, sim_session, stamp_nanoseconds
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

pytestmark = pytest.mark.dds

NS = '/robot1'
RATE = 50.0  # [Hz]
DT_NS = 20_000_000
R, L = 0.05, 0.4  # wheel radius, separation [m]
TIMEOUT = 0.5  # [s]
DEADLINE = 30.0  # [s] to wait for an event that must come (returns as soon as it does)


@pytest.fixture(scope='module')
def sim():
    """Run the node once for the module."""
    params = {'model': 'diff_drive', 'wheel_radius': R, 'wheel_separation': L,
              'cmd_vel_stamped': True, 'cmd_vel_timeout': TIMEOUT,
              'left_wheel_joint_name': 'left_j', 'right_wheel_joint_name': 'right_j'}
    with sim_session(params, remaps={'__ns': NS}, ready_topic=f'{NS}/odom') as session:
        yield session


@pytest.fixture
def probe(sim):
    """Reset and forget earlier messages."""
    _, probe = sim
    reset(probe)
    for topic, kind in (('odom', Odometry), ('joint_states', JointState),
                        ('diagnostics', DiagnosticArray),
                        ('cmd_input_applied', Float64MultiArray)):
        probe.subscribe(f'{NS}/{topic}', kind)
    probe.wait_for_subscriber(f'{NS}/wheel_speeds', Float64MultiArray)
    probe.wait_for_subscriber(f'{NS}/cmd_vel', TwistStamped)
    reset(probe)
    return probe


def reset(probe):
    """Call ~/reset, wait for an odom stamped after it (all older ones arrived), clear."""
    assert probe.call(Trigger, f'{NS}/robodyn_sim/reset', Trigger.Request()).success
    t_reset = time.time_ns()
    probe.wait_for(f'{NS}/odom', Odometry, lambda m: stamp_nanoseconds(m.header.stamp) > t_reset)
    probe.clear()


def stamped(probe, v, w, age=None):
    """Build a TwistStamped stamped now - age (age None: a zero stamp)."""
    msg = TwistStamped()
    msg.twist.linear.x = float(v)
    msg.twist.angular.z = float(w)
    if age is not None:
        now = probe.node.get_clock().now().nanoseconds - int(age * 1e9)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(now, 1_000_000_000)
    return msg


def wheels(*values):
    """Float64MultiArray [left, right] (or any length)."""
    return Float64MultiArray(data=[float(v) for v in values])


def publish_until_stopped(probe, topic, msg, duration):
    """
    Publish ``msg`` for ``duration`` s, then wait for the timeout's zero-twist tick.

    Every tick before it has then arrived (one writer delivers in order), so a check of the
    moving ticks sees them all however late the probe's reader runs.
    """
    probe.publish_for(topic, msg, duration=duration)
    t_last = time.time_ns()
    odoms = probe.messages[f'{NS}/odom']
    probe.wait_until(lambda: any(m.twist.twist.linear.x == 0.0 and m.twist.twist.angular.z == 0.0
                                 and stamp_nanoseconds(m.header.stamp) > t_last
                                 for m in odoms), DEADLINE, 'the timeout stop')


def check_arc(odoms, v, w, tol=1e-9):
    """Every tick applying (v, w) lies on the arc; returns the number of such ticks."""
    seg = [m for m in odoms if m.twist.twist.linear.x != 0.0 or m.twist.twist.angular.z != 0.0]
    assert len(seg) >= 10
    t_first = stamp_nanoseconds(seg[0].header.stamp)
    for m in seg:
        assert m.twist.twist.linear.x == pytest.approx(v, abs=1e-12)
        assert m.twist.twist.angular.z == pytest.approx(w, abs=1e-12)
        n = (stamp_nanoseconds(m.header.stamp) - t_first) // DT_NS + 1
        ex, ey, eth = arc((0.0, 0.0, 0.0), v, w, n / RATE)
        p = m.pose.pose
        assert p.position.x == pytest.approx(ex, abs=tol)
        assert p.position.y == pytest.approx(ey, abs=tol)
        assert math.cos(yaw_of(p.orientation) - eth) == pytest.approx(1.0, abs=tol)
    return seg


def test_frames_compose_with_namespace_and_prefix(probe):
    odom = probe.wait_for(f'{NS}/odom', Odometry)[-1]
    assert (odom.header.frame_id, odom.child_frame_id) == ('robot1/odom', 'robot1/base_link')
    results = probe.set_parameters({'tf_frame_prefix': '/fleet/a/', 'base_frame_id': '/base'},
                                   node=f'{NS}/robodyn_sim')
    t_set = time.time_ns()  # the change was applied before the node answered
    try:
        assert all(r.successful for r in results)
        # Odoms queued before the change still arrive: only one stamped after the answer
        # (a tick that started after the change) proves the new frames.
        odom = probe.wait_for(f'{NS}/odom', Odometry,
                              lambda m: stamp_nanoseconds(m.header.stamp) > t_set)[0]
        assert (odom.header.frame_id, odom.child_frame_id) == ('fleet/a/odom', 'fleet/a/base')
    finally:
        probe.set_parameters({'tf_frame_prefix': '', 'base_frame_id': 'base_link'},
                             node=f'{NS}/robodyn_sim')


def test_wheel_speeds_drive_and_joint_states(probe):
    left, right = 2.0, 5.0  # [rad/s]
    publish_until_stopped(probe, f'{NS}/wheel_speeds', wheels(left, right), 0.8)
    v, w = R * (right + left) / 2, R * (right - left) / L
    seg = check_arc(probe.messages[f'{NS}/odom'], v, w)
    t_first = stamp_nanoseconds(seg[0].header.stamp)
    joints = [j for j in probe.messages[f'{NS}/joint_states']
              if t_first <= stamp_nanoseconds(j.header.stamp) <=
              stamp_nanoseconds(seg[-1].header.stamp)]
    assert len(joints) >= 10
    for j in joints:
        n = (stamp_nanoseconds(j.header.stamp) - t_first) // DT_NS + 1
        assert list(j.name) == ['left_j', 'right_j']
        assert list(j.velocity) == [left, right]
        assert list(j.position) == pytest.approx([left * n / RATE, right * n / RATE], abs=1e-9)
    applied = [tuple(m.data[3:]) for m in probe.messages[f'{NS}/cmd_input_applied']
               if m.data[3] != 0.0]
    assert applied and all(u == (right, left) for u in applied)  # u = (omega_r, omega_l)


def test_wrong_length_and_nan_wheels_rejected(probe):
    diag = probe.wait_for(f'{NS}/diagnostics', DiagnosticArray)[-1]
    before = int(diagnostic_values(diag)['commands rejected'])
    for msg in (wheels(1.0), wheels(1.0, 2.0, 3.0), wheels(), wheels(math.nan, 1.0),
                wheels(1.0, -math.inf)):
        probe.publish(f'{NS}/wheel_speeds', msg)
    probe.wait_for(f'{NS}/diagnostics', DiagnosticArray,
                   lambda d: int(diagnostic_values(d)['commands rejected']) >= before + 5,
                   DEADLINE)
    for m in probe.messages[f'{NS}/odom']:
        p = m.pose.pose.position
        assert (p.x, p.y, m.twist.twist.linear.x) == (0.0, 0.0, 0.0)
    # Finite but absurd speeds overflow no state: the node keeps ticking with finite output.
    probe.clear()
    probe.publish_for(f'{NS}/wheel_speeds', wheels(1e308, -1e308), duration=0.2)
    odoms = probe.wait_for(f'{NS}/odom', Odometry, count=5)
    assert all(math.isfinite(m.pose.pose.position.x) and
               math.isfinite(m.twist.twist.angular.z) for m in odoms)


def test_twist_stamped_zero_and_fresh_stamps_drive(probe):
    v, w = 0.2, -0.5
    publish_until_stopped(probe, f'{NS}/cmd_vel', stamped(probe, v, w), 0.5)  # zero stamp
    check_arc(probe.messages[f'{NS}/odom'], v, w)
    reset(probe)
    publish_until_stopped(probe, f'{NS}/cmd_vel', stamped(probe, v, w, age=0.0), 0.5)
    check_arc(probe.messages[f'{NS}/odom'], v, w)


def test_stale_twist_stamped_dropped(probe):
    diag = probe.wait_for(f'{NS}/diagnostics', DiagnosticArray)[-1]
    before = int(diagnostic_values(diag)['stale stamped commands'])
    for _ in range(5):
        probe.publish(f'{NS}/cmd_vel', stamped(probe, 0.3, 0.0, age=4 * TIMEOUT))
        probe.spin_for(0.05)
    probe.wait_for(f'{NS}/diagnostics', DiagnosticArray,
                   lambda d: int(diagnostic_values(d)['stale stamped commands']) >= before + 5,
                   DEADLINE)
    assert all(m.twist.twist.linear.x == 0.0 and m.pose.pose.position.x == 0.0
               for m in probe.messages[f'{NS}/odom'])


def test_live_timeout_counts_from_the_command_stamp(probe):
    node = f'{NS}/robodyn_sim'
    assert all(r.successful for r in probe.set_parameters({'cmd_vel_timeout': 0.2}, node=node))
    try:
        msg = stamped(probe, 0.1, 0.0, age=0.0)
        t_cmd = stamp_nanoseconds(msg.header.stamp)
        probe.publish(f'{NS}/cmd_vel', msg)
        odoms = probe.messages[f'{NS}/odom']
        probe.wait_until(lambda: any(stamp_nanoseconds(m.header.stamp) > t_cmd + 0.3e9
                                     for m in odoms), DEADLINE, 'ticks past the timeout')
        moving = [stamp_nanoseconds(m.header.stamp) for m in odoms
                  if m.twist.twist.linear.x != 0.0]
        assert moving, 'the command was not applied'
        # The hold ends exactly when a tick's stamp is more than 0.2 s after the command's.
        assert max(moving) - t_cmd <= 0.2e9
        after = [stamp_nanoseconds(m.header.stamp) for m in odoms
                 if stamp_nanoseconds(m.header.stamp) > max(moving)]
        assert after and min(after) - t_cmd > 0.2e9
        assert all(m.twist.twist.linear.x == 0.0 for m in odoms
                   if stamp_nanoseconds(m.header.stamp) > t_cmd + 0.2e9)
    finally:
        probe.set_parameters({'cmd_vel_timeout': TIMEOUT}, node=node)


def test_publish_joint_states_false_stops_them_while_odom_continues(probe):
    node = f'{NS}/robodyn_sim'
    joints = probe.messages[f'{NS}/joint_states']
    probe.wait_for(f'{NS}/joint_states', JointState)
    (result,) = probe.set_parameters({'publish_joint_states': False}, node=node)
    try:
        assert result.successful, result.reason
        t_set = time.time_ns()
        after = probe.wait_for(f'{NS}/odom', Odometry,
                               lambda m: stamp_nanoseconds(m.header.stamp) > t_set, count=10)
        t_first = stamp_nanoseconds(after[0].header.stamp)
        late = [j for j in joints if stamp_nanoseconds(j.header.stamp) >= t_first]
        assert not late, f'{len(late)} joint_states after publish_joint_states: false'
    finally:
        (result,) = probe.set_parameters({'publish_joint_states': True}, node=node)
    assert result.successful, result.reason
    t_restored = time.time_ns()
    probe.wait_for(f'{NS}/joint_states', JointState,
                   lambda j: stamp_nanoseconds(j.header.stamp) > t_restored)


def test_nan_and_inf_twist_stamped_rejected_state_untouched(probe):
    v, w = 0.2, 0.0
    before = int(diagnostic_values(probe.wait_for(f'{NS}/diagnostics', DiagnosticArray)[-1])
                 ['commands rejected'])
    probe.publish_for(f'{NS}/cmd_vel', stamped(probe, v, w), duration=0.3)  # zero stamp
    bad = []
    for field, value in (('linear.x', math.nan), ('angular.z', math.inf),
                         ('linear.y', math.nan), ('angular.x', -math.inf)):
        msg = stamped(probe, 0.1, 0.0)
        part, axis = field.split('.')
        setattr(getattr(msg.twist, part), axis, value)
        bad.append(msg)
    bad.append(stamped(probe, math.nan, 0.0, age=0.0))  # a fresh stamp does not excuse a NaN
    t_bad = time.time_ns()
    for msg in bad:
        probe.publish(f'{NS}/cmd_vel', msg)
    probe.wait_for(f'{NS}/diagnostics', DiagnosticArray,
                   lambda d: int(diagnostic_values(d)['commands rejected']) >= before + 5,
                   DEADLINE)
    # The held command stays the last valid one; poses stay finite and on the arc.
    odoms = probe.messages[f'{NS}/odom']
    after = [m for m in odoms if stamp_nanoseconds(m.header.stamp) > t_bad]
    assert after
    assert all(m.twist.twist.linear.x == pytest.approx(v, abs=1e-12) for m in after
               if stamp_nanoseconds(m.header.stamp) < t_bad + 0.4e9)
    check_arc(odoms, v, w)


def test_live_linear_acceleration_ramps_a_step_per_tick(probe):
    """linear.x.max_acceleration bounds |dv| <= a dt per tick: v_n = min(v_cmd, n a dt)."""
    node = f'{NS}/robodyn_sim'
    a, v_cmd = 0.5, 0.2  # [m/s^2], [m/s]: 0.01 m/s per tick, the command at tick 20
    before = int(diagnostic_values(probe.wait_for(f'{NS}/diagnostics', DiagnosticArray)[-1])
                 ['ticks limited'])
    (result,) = probe.set_parameters({'linear.x.max_acceleration': a}, node=node)
    try:
        assert result.successful, result.reason
        probe.publish_for(f'{NS}/cmd_vel', stamped(probe, v_cmd, 0.0), duration=0.8)
        seg = probe.wait_for(f'{NS}/odom', Odometry, lambda m: m.twist.twist.linear.x != 0.0,
                             timeout=DEADLINE, count=30)
        t_first = stamp_nanoseconds(seg[0].header.stamp)
        for m in seg:
            n = (stamp_nanoseconds(m.header.stamp) - t_first) // DT_NS + 1
            assert m.twist.twist.linear.x == pytest.approx(min(v_cmd, n * a / RATE), abs=1e-9)
            assert m.twist.twist.angular.z == pytest.approx(0.0, abs=1e-12)
        assert n >= 25  # the cruise phase was reached
        # The 19 ramp ticks are counted as limited, like the other limits' ticks.
        probe.wait_for(f'{NS}/diagnostics', DiagnosticArray,
                       lambda d: int(diagnostic_values(d)['ticks limited']) >= before + 19,
                       DEADLINE)
    finally:
        (result,) = probe.set_parameters({'linear.x.max_acceleration': math.nan}, node=node)
    assert result.successful, result.reason
