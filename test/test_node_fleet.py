"""
A fleet in one sim_node over real DDS (the installed executable): robots driven independently.

Each robot's odom is checked against the closed-form arc written in closed_forms.arc (not the
core's code) from the robot's own initial pose, at the tick count read from the stamps; the
frames, the one TFMessage per tick, the services, per-robot parameters, live refusals and live
add / remove are checked against what doc/fleet.md says.
"""

import math
import time
import zlib

from closed_forms import assert_on_arc
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry
import pytest
from rosproc import (allocate_domain, DEADLINE, deliver, import_optional, NODE_NAME, Probe,
                     RosProcess, sim_session, stamp_nanoseconds)
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

pytestmark = pytest.mark.dds

RATE = 50.0  # [Hz]
DT_NS = 20_000_000
TIMEOUT = 0.5  # [s]


def twist(v, w):
    """Return a Twist (v [m/s], w [rad/s])."""
    msg = Twist()
    msg.linear.x = float(v)
    msg.angular.z = float(w)
    return msg


def moving(odoms, v, w, contiguous=True):
    """
    Return (first stamp [ns], messages) of the ticks that applied (v, w).

    ``contiguous``: every tick arrived (False: the stamps are on the tick grid, a reader that
    fell behind under load may have missed some; each pose is checked at its own stamp).
    """
    seg = [m for m in odoms if abs(m.twist.twist.linear.x - v) < 1e-12 and
           abs(m.twist.twist.angular.z - w) < 1e-12]
    assert len(seg) >= 10, f'only {len(seg)} ticks applied ({v}, {w})'
    stamps = [stamp_nanoseconds(m.header.stamp) for m in seg]
    steps = [b - a for a, b in zip(stamps, stamps[1:])]
    if contiguous:
        assert all(d == DT_NS for d in steps), 'ticks not contiguous'
    else:
        assert all(d > 0 and d % DT_NS == 0 for d in steps), 'stamps off the tick grid'
    return stamps[0], seg


def drive(probe, commands, duration):
    """Publish each robot's command at 20 Hz for ``duration`` s, all in the same loop."""
    pubs = {name: probe.publisher(f'{name}/cmd_vel', Twist) for name in commands}
    for name in commands:
        probe.wait_for_subscriber(f'{name}/cmd_vel', Twist)
    end = time.monotonic() + duration
    while time.monotonic() < end:
        for name, (v, w) in commands.items():
            pubs[name].publish(twist(v, w))
        probe.spin_for(0.05)


# --- two robots: a diff_drive and a bicycle with their own parameters ---------------------

TWO = {
    'robots': ['tb', 'car'], 'cmd_vel_timeout': TIMEOUT, 'noise_seed': 3,
    'tb.initial_pose.x': 1.0, 'tb.initial_pose.y': -2.0, 'tb.initial_pose.yaw': 0.5,
    'car.model': 'bicycle', 'car.wheelbase': 0.5, 'car.initial_pose.x': -3.0,
    'car.publish_joint_states': False, 'car.base_frame_id': 'base_footprint',
}
TWO_X0 = {'tb': (1.0, -2.0, 0.5), 'car': (-3.0, 0.0, 0.0)}


@pytest.fixture(scope='module')
def two():
    """One fleet node of two robots for the module."""
    with sim_session(TWO, ready_topic='tb/odom') as session:
        yield session


@pytest.fixture
def probe2(two):
    """Reset every robot and forget earlier messages."""
    _, probe = two
    assert probe.call(Trigger, '/robodyn_sim/reset', Trigger.Request()).success
    t_reset = time.time_ns()
    for name in TWO_X0:
        probe.subscribe(f'{name}/odom', Odometry)
        probe.wait_for(f'{name}/odom', Odometry,
                       lambda m: stamp_nanoseconds(m.header.stamp) > t_reset)
    probe.clear()
    return probe


def test_two_robots_driven_independently_each_follow_their_arc(probe2):
    commands = {'tb': (0.2, 0.5), 'car': (0.6, -0.4)}
    for name in commands:
        probe2.subscribe(f'{name}/pose', PoseStamped)
        probe2.subscribe(f'{name}/cmd_vel_applied', TwistStamped)
        probe2.subscribe(f'{name}/cmd_input_applied', Float64MultiArray)
    drive(probe2, commands, 1.2)
    t_last = time.time_ns()
    for name, (v, w) in commands.items():
        # The timeout's stop tick: every tick before it has arrived (one writer, in order).
        probe2.wait_for(f'{name}/odom', Odometry, lambda m: m.twist.twist.linear.x == 0.0 and
                        stamp_nanoseconds(m.header.stamp) > t_last, timeout=DEADLINE)
        t_first, seg = moving(probe2.messages[f'{name}/odom'], v, w)
        assert len(seg) >= 40
        assert_on_arc(seg, t_first, TWO_X0[name], v, w, RATE)
        assert seg[0].header.frame_id == f'{name}/odom'
    assert probe2.messages['tb/odom'][0].child_frame_id == 'tb/base_link'
    assert probe2.messages['car/odom'][0].child_frame_id == 'car/base_footprint'
    # The bicycle's applied input is (v, phi) with phi = atan(w L / v), L its own wheelbase
    # (cmd_input_applied rows: sec, nanosec, epoch, u).
    rows = [m.data for m in probe2.messages['car/cmd_input_applied'] if m.data[3] == 0.6]
    assert rows and rows[0][4] == pytest.approx(math.atan(-0.4 * 0.5 / 0.6))
    body = [a for a in probe2.messages['car/cmd_vel_applied'] if a.twist.linear.x == 0.6]
    assert body and body[0].twist.angular.z == pytest.approx(-0.4)
    assert probe2.messages['tb/pose'][0].header.frame_id == 'tb/odom'


def test_one_tf_message_per_tick_carries_every_robot(probe2):
    tf2_msgs = import_optional('tf2_msgs.msg', 'tf2_msgs')
    msgs = probe2.subscribe('/tf', tf2_msgs.TFMessage)
    probe2.wait_until(lambda: len(msgs) >= 5, DEADLINE, '/tf messages')
    for msg in msgs:
        pairs = [(t.header.frame_id, t.child_frame_id) for t in msg.transforms]
        assert pairs == [('tb/odom', 'tb/base_link'), ('car/odom', 'car/base_footprint')]
        assert len({stamp_nanoseconds(t.header.stamp) for t in msg.transforms}) == 1
    stamps = [stamp_nanoseconds(m.transforms[0].header.stamp) for m in msgs]
    assert len(set(stamps)) == len(stamps)  # one message per tick


def test_reset_one_robot_leaves_the_other_moving(probe2):
    drive(probe2, {'tb': (0.3, 0.0), 'car': (0.3, 0.0)}, 0.6)
    assert probe2.call(Trigger, '/tb/reset', Trigger.Request()).success
    t_reset = time.time_ns()
    after = probe2.wait_for('tb/odom', Odometry, lambda m: stamp_nanoseconds(m.header.stamp) >
                            t_reset + 2 * DT_NS, timeout=DEADLINE)
    assert after[-1].pose.pose.position.x == TWO_X0['tb'][0]
    car = probe2.wait_for('car/odom', Odometry, lambda m: stamp_nanoseconds(m.header.stamp) >
                          t_reset + 2 * DT_NS, timeout=DEADLINE)[0].pose.pose.position.x
    assert car > TWO_X0['car'][0] + 0.1  # not reset (it stops on its own timeout later)
    probe2.wait_until(lambda: probe2.messages['car/odom'][-1].twist.twist.linear.x == 0.0,
                      DEADLINE, 'the car to time out')
    assert probe2.call(Trigger, '/robodyn_sim/reset', Trigger.Request()).success
    t_reset = time.time_ns()
    probe2.wait_for('car/odom', Odometry, lambda m: stamp_nanoseconds(m.header.stamp) >
                    t_reset + 2 * DT_NS)
    assert probe2.messages['car/odom'][-1].pose.pose.position.x == TWO_X0['car'][0]


def test_diagnostics_one_status_per_robot_and_one_for_the_node(probe2):
    array = probe2.wait_for('diagnostics', DiagnosticArray, timeout=DEADLINE)[-1]
    names = [s.name for s in array.status]
    assert names == ['robodyn_sim: simulator', 'robodyn_sim: tb', 'robodyn_sim: car']
    node = {kv.key: kv.value for kv in array.status[0].values}
    assert node['robots'] == '2' and 'stepping p50/p99/max [ms]' in node
    assert 'publishing p50/p99/max [ms]' in node and float(node['achieved rate [Hz]']) > 10
    assert 'tick period jitter p50/p99/max [ms]' in node  # the wall-clock driver's
    car = {kv.key: kv.value for kv in array.status[2].values}
    assert array.status[2].hardware_id == 'bicycle (exact)'
    assert car['frames'] == 'car/odom -> car/base_footprint' and 'commands accepted' in car


def test_per_robot_parameters_live_and_refusals_naming_them(probe2):
    get = probe2.get_parameters
    assert get(['car.wheelbase', 'car.model']) == [0.5, 'bicycle']
    assert get(['tb.model']) in ([None], [])  # declared, not set: the node's model
    # A valid live change of one robot takes effect: the bicycle's joint_states switched on.
    joints = probe2.subscribe('car/joint_states', JointState)
    assert probe2.set_parameters({'car.publish_joint_states': True})[0].successful
    probe2.wait_until(lambda: len(joints) >= 3, DEADLINE, 'car/joint_states')
    for params, reason in [
            ({'car.wheelbase': -1.0}, 'car.wheelbase out of range'),  # the descriptor's range
            ({'car.model': 'unicycle'}, 'read-only'),
            ({'tb.linear.x.min_velocity': 0.2}, "parameter 'tb.linear.x.min_velocity'"),
            ({'robots': ['tb', 'tb']}, "'tb' is given twice"),
            ({'robots': ['tb', '2x']}, "'2x' is not a valid robot name"),
            ({'robots': ['tb', 'car', 'model']}, "'model' is not allowed as a robot name")]:
        result = probe2.set_parameters(params)[0]
        assert not result.successful and reason in result.reason, (params, result.reason)
    assert get(['car.wheelbase', 'robots']) == [0.5, ['tb', 'car']]
    assert probe2.set_parameters({'car.publish_joint_states': False})[0].successful


# --- five robots, and live add / remove ---------------------------------------------------

FIVE = ['r0', 'r1', 'r2', 'r3', 'r4']
FIVE_PARAMS = {'robots': FIVE, 'model': 'unicycle', 'cmd_vel_timeout': 0.0,
               **{f'{r}.initial_pose.y': 2.0 * i for i, r in enumerate(FIVE)},
               'late.initial_pose.x': 5.0, 'late.model': 'diff_drive'}


def test_five_robots_each_on_its_arc_and_live_add_remove_leaves_the_others_moving():
    with sim_session(FIVE_PARAMS, ready_topic='r4/odom') as (proc, probe):
        commands = {r: (0.1 * (i + 1), 0.2 * (i - 2)) for i, r in enumerate(FIVE)}
        for r in FIVE:
            probe.subscribe(f'{r}/odom', Odometry)
        drive(probe, commands, 1.0)  # timeout 0: they keep moving after this
        # Add 'late' (its start-up parameters from -p) and remove r4 while the others move.
        # Each step waits on its own event (deadlines are generous: they cost nothing when
        # the event comes, and a loaded machine makes declaring, discovery and delivery slow):
        # the node's log line once the fleet changed, late's publisher in the graph, then
        # its messages.
        late = probe.subscribe('late/odom', Odometry)
        assert probe.set_parameters({'robots': FIVE[:4] + ['late']})[0].successful
        proc.wait_for_output('fleet: r0, r1, r2, r3, late', DEADLINE)
        probe.wait_until(lambda: probe.node.count_publishers('/late/odom') > 0, DEADLINE,
                         'late/odom in the graph', proc.output)
        probe.wait_until(lambda: len(late) >= 5, DEADLINE, 'late/odom messages', proc.output)
        # r4 left before late's first tick: nothing of r4 may be stamped after this, and the
        # others' odoms stamped after it prove their readers caught up (no fixed wait).
        t_change = stamp_nanoseconds(late[0].header.stamp)
        probe.wait_until(lambda: all(
            any(stamp_nanoseconds(m.header.stamp) > t_change + 5 * DT_NS
                for m in probe.messages[f'{r}/odom']) for r in FIVE[:4]), DEADLINE,
            'odoms of r0..r3 after the change')
        assert all(m.pose.pose.position.x == 5.0 and m.pose.pose.position.y == 0.0 for m in late)
        assert late[0].child_frame_id == 'late/base_link'
        assert probe.get_parameters(['late.model']) == ['diff_drive']
        gone = [m for m in probe.messages['r4/odom']
                if stamp_nanoseconds(m.header.stamp) >= t_change]
        assert not gone
        probe.wait_until(lambda: probe.node.count_publishers('/r4/odom') == 0 and
                         probe.node.count_subscribers('/r4/cmd_vel') == 0, DEADLINE,
                         "r4's publishers and subscriptions gone from the graph")
        for i, r in enumerate(FIVE[:4]):  # undisturbed: one arc across the change
            v, w = commands[r]
            t_first, seg = moving(probe.messages[f'{r}/odom'], v, w, contiguous=False)
            assert stamp_nanoseconds(seg[-1].header.stamp) > t_change
            assert_on_arc(seg, t_first, (0.0, 2.0 * i, 0.0), v, w, RATE, lossy=True)
        # The added robot is driven like the others.
        drive(probe, {'late': (0.4, 0.0)}, 0.6)  # it keeps moving (timeout 0)
        probe.wait_until(lambda: sum(m.twist.twist.linear.x == 0.4 for m in late) >= 10,
                         DEADLINE, '10 moving ticks of late')
        t_first, seg = moving(late, 0.4, 0.0, contiguous=False)
        assert_on_arc(seg, t_first, (5.0, 0.0, 0.0), 0.4, 0.0, RATE, lossy=True)


def test_namespaced_fleet_composes_namespace_robot_and_frame():
    params = {'robots': ['a', 'b'], 'b.tf_frame_prefix': 'custom'}
    with sim_session(params, ros_extra=['-r', '__ns:=/sim'], ready_topic='/sim/a/odom') as \
            (_, probe):
        a = probe.wait_for('/sim/a/odom', Odometry)[-1]
        b = probe.wait_for('/sim/b/odom', Odometry)[-1]
        assert (a.header.frame_id, a.child_frame_id) == ('sim/a/odom', 'sim/a/base_link')
        assert (b.header.frame_id, b.child_frame_id) == ('custom/odom', 'custom/base_link')
        drive_ns = probe.publisher('/sim/b/cmd_vel', Twist)
        probe.wait_for_subscriber('/sim/b/cmd_vel', Twist)
        drive_ns.publish(twist(0.5, 0.0))
        probe.wait_for('/sim/b/odom', Odometry, lambda m: m.twist.twist.linear.x == 0.5)
        assert probe.call(Trigger, '/sim/b/reset', Trigger.Request()).success
        assert probe.call(Trigger, '/sim/robodyn_sim/reset', Trigger.Request()).success


# --- a fleet equals its robots run alone, bit for bit, noise included ---------------------

STEPPED = {'publish_clock': True, 'step_mode': True, 'step_count': 5, 'cmd_vel_timeout': 0.0,
           'process_noise_std': [0.02, 0.02, 0.01], 'noise_seed': 1234,
           'linear.x.max_acceleration': 2.0, 'publish_joint_states': False}
CAR = {'model': 'bicycle', 'wheelbase': 0.3}
SCHEDULE = [(0.6, 0.8), (1.0, -0.5), (-0.3, 0.2)]  # each command, then 3 steps of 5 ticks


def _stepped_run(params, prefixes):
    """Run the schedule on one node; return {prefix: {stamp [ns]: odom fields}}."""
    with allocate_domain() as lease, RosProcess(lease.domain_id, params=params) as proc, \
            Probe(lease.domain_id, 'fleet_twin_probe') as probe:
        odoms = {p: probe.subscribe(f'/{p}odom', Odometry) for p in prefixes}
        pubs = {p: probe.publisher(f'/{p}cmd_vel', Twist) for p in prefixes}
        probe.wait_until(lambda: all(pub.get_subscription_count() > 0 for pub in pubs.values())
                         and all(probe.node.count_publishers(f'/{p}odom') > 0
                                 for p in prefixes), 20.0, f'the node:\n{proc.output()}')
        probe.sync_readers()
        for k, (v, w) in enumerate(SCHEDULE):
            for p, pub in pubs.items():
                pub.publish(twist(v, w))
                deliver(pub)
            for _ in range(3):
                assert probe.call(Trigger, f'/{NODE_NAME}/step', Trigger.Request()).success
        ticks = 3 * 5 * len(SCHEDULE)
        probe.wait_until(lambda: all(len(o) >= ticks for o in odoms.values()), 10.0,
                         f'{ticks} ticks')
        out = {}
        for p, msgs in odoms.items():
            out[p] = {stamp_nanoseconds(m.header.stamp): (
                m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.orientation.z,
                m.pose.pose.orientation.w, m.twist.twist.linear.x, m.twist.twist.angular.z)
                for m in msgs}
        return out


def test_a_fleet_node_equals_its_robots_alone_bit_for_bit_with_noise():
    # Each robot alone is a one-robot node with the robot's parameters and the seed
    # doc/fleet.md gives it (noise_seed + CRC-32 of its name): a wrong seed, a shared noise
    # stream or a batch that rounds differently would change the bits.
    fleet = _stepped_run({**STEPPED, 'robots': ['a', 'b'],
                          **{f'b.{k}': v for k, v in CAR.items()}}, ['a/', 'b/'])
    seeds = {name: (1234 + zlib.crc32(name.encode())) % 2**62 for name in 'ab'}
    alone_a = _stepped_run({**STEPPED, 'noise_seed': seeds['a']}, [''])['']
    alone_b = _stepped_run({**STEPPED, **CAR, 'noise_seed': seeds['b']}, [''])['']
    ticks = 3 * 5 * len(SCHEDULE)
    assert sorted(fleet['a/']) == sorted(alone_a) == [k * DT_NS for k in range(1, ticks + 1)]
    assert fleet['a/'] == alone_a  # floats compared exactly
    assert fleet['b/'] == alone_b
