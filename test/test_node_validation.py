"""
sim_node over DDS against the validation gaps of issue 9: start-up types, live bounds, reads.

Start-up: a wrong type for a parameter rclpy itself declares (``use_sim_time``,
``start_type_description_service``) in a params file (on the command line: once here, every
case in-process in test_node_startup.py, with the integer refusal), and an unparsable params
file, are one line of output and exit 2. Live (one node for the module):
a positive min_velocity is refused with the reason and the robot, given no command, stays
exactly where it was; an undeclared parameter is refused naming it; process_noise_std reads
back at its default (empty); an initialpose with a valid unnormalised quaternion of huge or
tiny components is applied (a quarter turn), one beyond the position bound is rejected with
a short log line.
"""

import math

from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
import pytest
from rosproc import allocate_domain, RosProcess, sim_session, stamp_nanoseconds

pytestmark = pytest.mark.dds

X0 = (1.0, 2.0, 0.5)
PARAMS = {'model': 'unicycle', 'publish_rate': 50.0, 'initial_pose.x': X0[0],
          'initial_pose.y': X0[1], 'initial_pose.yaw': X0[2], 'publish_joint_states': False,
          'enable_odom_tf': False}


def yaw_of(q):
    """Heading of a planar quaternion (independent of the node's formula: z, w only)."""
    return 2.0 * math.atan2(q.z, q.w)


@pytest.fixture(scope='module')
def domain():
    """One domain for the short-lived processes of this module."""
    with allocate_domain() as lease:
        yield lease.domain_id


def _one_line_exit_2(proc):
    rc = proc.wait(timeout=20.0)
    out = proc.output()
    lines = [line for line in out.splitlines() if line.strip()]
    assert rc == 2, out
    assert len(lines) == 1, out
    assert 'Traceback' not in out
    return lines[0]


@pytest.mark.parametrize('name, value, allowed', [
    ('use_sim_time', 1, 'true or false'), ('use_sim_time', 'maybe', 'true or false'),
    ('start_type_description_service', 5, 'true or false')])
def test_wrong_type_of_an_rclpy_parameter_is_one_line(domain, tmp_path, name, value, allowed):
    path = tmp_path / 'p.yaml'
    path.write_text(f'robodyn_sim:\n  ros__parameters:\n    {name}: {value}\n')
    # From a params file (the -p form of each, node object and message, is in-process in
    # test_node_startup.py; the first case keeps it here too, as a process).
    runs = [{'params_files': [str(path)]}]
    if (name, value) == ('use_sim_time', 1):
        runs.append({'params': {name: value}})
    for kwargs in runs:
        with RosProcess(domain, **kwargs) as proc:
            line = _one_line_exit_2(proc)
        assert line == (f'[robodyn_sim] invalid parameter: parameter {name!r}: {value} has the '
                        f'wrong type; allowed: {allowed}')


def test_unparsable_params_file_is_one_line(domain, tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('robodyn_sim:\n  ros__parameters:\n    model: [unclosed\n')
    with RosProcess(domain, params_files=[str(bad)]) as proc:
        line = _one_line_exit_2(proc)
    assert line.startswith('[robodyn_sim] invalid arguments: ') and str(bad) in line


@pytest.fixture(scope='module')
def node():
    """One unicycle sim_node for the live checks; yield (process, probe)."""
    with sim_session(PARAMS) as session:
        yield session


def _odom_after(probe, stamp_ns, count):
    return probe.wait_for('odom', Odometry,
                          lambda m: stamp_nanoseconds(m.header.stamp) > stamp_ns, count=count)


def test_positive_min_velocity_refused_live_and_the_robot_stays(node):
    _, probe = node
    for name in ('linear.x.min_velocity', 'angular.z.min_velocity'):
        for value in (0.2, 1e308):
            (result,) = probe.set_parameters({name: value})
            assert not result.successful
            assert repr(name) in result.reason and 'contain 0' in result.reason, result.reason
            assert math.isnan(probe.get_parameters([name])[0])
    # No command was ever sent: every odom is the initial pose, at rest.
    last = probe.wait_for('odom', Odometry)[-1]
    for m in _odom_after(probe, stamp_nanoseconds(last.header.stamp), 25):
        p = m.pose.pose
        assert (p.position.x, p.position.y) == (X0[0], X0[1])
        assert yaw_of(p.orientation) == pytest.approx(X0[2], abs=1e-12)
        assert m.twist.twist.linear.x == 0.0 and m.twist.twist.angular.z == 0.0


def test_undeclared_parameter_refused_naming_it(node):
    _, probe = node
    (result,) = probe.set_parameters({'no_such_parameter': 1.0})
    assert not result.successful
    assert 'no_such_parameter' in result.reason and '[]' not in result.reason, result.reason


def test_process_noise_std_readable_at_its_default(node):
    from rcl_interfaces.msg import ParameterType
    from rcl_interfaces.srv import GetParameters
    _, probe = node
    req = GetParameters.Request(names=['process_noise_std'])
    (value,) = probe.call(GetParameters, '/robodyn_sim/get_parameters', req).values
    assert value.type == ParameterType.PARAMETER_DOUBLE_ARRAY
    assert list(value.double_array_value) == []


def _pose(x, y, qz, qw):
    msg = PoseWithCovarianceStamped()
    msg.header.frame_id = 'odom'
    msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
    msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = qz, qw
    return msg


@pytest.mark.parametrize('scale', [1e200, 1e-200])
def test_initialpose_with_an_unnormalised_quaternion_is_applied(node, scale):
    proc, probe = node
    probe.wait_for_subscriber('initialpose', PoseWithCovarianceStamped)
    target_x = 5.0 + math.log10(scale)  # a different place per case
    probe.publish('initialpose', _pose(target_x, -1.0, scale, scale))
    odoms = probe.subscribe('odom', Odometry)
    probe.wait_until(lambda: any(m.pose.pose.position.x == target_x for m in odoms), 5.0,
                     'the teleport')
    m = next(m for m in odoms if m.pose.pose.position.x == target_x)
    assert m.pose.pose.position.y == -1.0
    assert yaw_of(m.pose.pose.orientation) == pytest.approx(math.pi / 2, abs=1e-12)


def test_initialpose_beyond_the_bound_is_rejected_in_a_short_line(node):
    proc, probe = node
    probe.wait_for_subscriber('initialpose', PoseWithCovarianceStamped)
    last = probe.wait_for('odom', Odometry)[-1]
    probe.publish('initialpose', _pose(1e200, 0.0, 0.0, 1.0))
    proc.wait_for_output('initialpose with a position beyond 1e+07 m', timeout=5.0)
    lines = [ln for ln in proc.output().splitlines() if 'initialpose with a position' in ln]
    assert len(lines[-1]) < 300, lines[-1]
    # Every odom from before the rejection to well after it is where the robot was.
    after = _odom_after(probe, stamp_nanoseconds(last.header.stamp), 10)
    assert all(m.pose.pose.position.x == last.pose.pose.position.x for m in after)


def test_overflowing_command_is_rejected_and_the_robot_stops_at_the_timeout():
    # diff_drive, linear.x = 1e308: once held and never timing out (the inverse kinematics
    # overflowed at every tick); now refused on arrival, counted, and the last valid command
    # times out cmd_vel_timeout after it was accepted although 1e308 keeps arriving.
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import Twist
    from rosproc import diagnostic_values
    timeout = 0.5
    with sim_session({'model': 'diff_drive', 'cmd_vel_timeout': timeout,
                      'enable_odom_tf': False}) as (_, probe):
        probe.wait_for_subscriber('cmd_vel', Twist)
        probe.sync_readers()
        counts = diagnostic_values(probe.wait_for('diagnostics', DiagnosticArray)[-1])
        good, bad = Twist(), Twist()
        good.linear.x, bad.linear.x = 0.3, 1e308
        probe.publish_for('cmd_vel', good, duration=0.3)
        probe.wait_for('odom', Odometry, lambda m: m.twist.twist.linear.x == 0.3)
        probe.publish_for('cmd_vel', bad, duration=2.0)
        odoms = probe.messages['odom']
        last_moving = max(stamp_nanoseconds(m.header.stamp) for m in odoms
                          if m.twist.twist.linear.x == 0.3)
        stopped = [m for m in odoms if stamp_nanoseconds(m.header.stamp) > last_moving]
        # Stopped for the rest of the flood: at least a second of ticks at zero speed.
        assert len(stopped) >= 50 and all(m.twist.twist.linear.x == 0.0 for m in stopped)
        assert all(math.isfinite(m.pose.pose.position.x) for m in odoms)
        diag = probe.wait_for('diagnostics', DiagnosticArray, lambda d: int(
            diagnostic_values(d)['commands rejected']) >= int(counts['commands rejected']) + 30,
            timeout=3.0)[-1]
        accepted = int(diagnostic_values(diag)['commands accepted'])
        assert accepted - int(counts['commands accepted']) <= 8  # the 0.3 s of good ones
