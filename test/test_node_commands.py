"""
How the node holds and filters commands, without DDS: CommandHold and the ~/reset filter.

The hold is the core's ``CommandHold`` (the node and the offline replay share it); the filter
is ``CommandIntake.take`` run on stand-in subscriptions that hand out (message, info)
pairs as rclpy's ``take_message`` does; the message checks are ``CommandIntake``'s handlers
fed real messages, in front of a real ``TickEngine``.
"""

import math
import threading
import types

from geometry_msgs.msg import Twist
import pytest
from robodyn_ros.core import CommandHold, RobotSpec, TickEngine
from robodyn_ros.node.intake import CommandIntake

NS_PER_S = 1_000_000_000


def test_timed_out_hold_stays_stopped_when_the_timeout_is_raised_or_disabled():
    hold = CommandHold(0.5, 3)
    hold.accept((0.0, 0.3, 0.1), 10.0)
    u, timed_out = hold.current(10.52)  # 0.52 s > 0.5 s: stopped, the command dropped
    assert u.tolist() == [0.0, 0.0, 0.0] and timed_out
    for timeout in (0.0, 100.0):  # a live cmd_vel_timeout change: 0 disables, 100 > the age
        hold.timeout = timeout
        u, timed_out = hold.current(10.54)
        assert u.tolist() == [0.0, 0.0, 0.0] and timed_out
    hold.accept((0.0, 0.2, 0.0), 11.0)  # only a new command moves the robot again
    assert hold.current(11.02)[0].tolist() == [0.0, 0.2, 0.0]
    assert not hold.current(11.02)[1]


def test_raising_the_timeout_before_it_expires_extends_the_hold():
    hold = CommandHold(0.5)
    hold.accept((0.3, 0.1), 10.0)
    assert hold.current(10.4)[0].tolist() == [0.3, 0.1]
    hold.timeout = 1.0
    assert hold.current(10.9)[0].tolist() == [0.3, 0.1] and not hold.current(10.9)[1]
    u, timed_out = hold.current(11.0001)  # 1.0001 s > the new 1 s
    assert u.tolist() == [0.0, 0.0] and timed_out


def test_timed_out_hold_stays_stopped_across_a_rewind_until_cleared():
    hold = CommandHold(0.5)
    hold.accept((0.3, 0.1), 10.0)
    assert hold.current(10.6)[1]
    hold.shift(-8.0)  # the clock jumped back 8 s to 2.6: a stopped robot stays stopped
    hold.timeout = 0.0
    u, timed_out = hold.current(2.62)
    assert u.tolist() == [0.0, 0.0] and timed_out
    hold.clear()  # ~/reset: as before the first command, zero and not timed out
    u, timed_out = hold.current(2.64)
    assert u.tolist() == [0.0, 0.0] and not timed_out


class _Subscription:
    """Stand-in for an rclpy subscription: ``handle.take_message`` pops (msg, info) pairs."""

    msg_type = object

    def __init__(self, taken):
        self.handle = self
        self._taken = list(taken)

    def take_message(self, msg_type, raw):
        return self._taken.pop(0) if self._taken else None


def test_reset_filter_uses_the_local_receive_time_not_the_senders_clock():
    reset_ns = 1_700_000_000 * NS_PER_S  # [ns, this machine's system clock]
    taken = [
        # A teleop whose clock is 5 s behind, received just after the reset: a new command.
        ('behind', {'source_timestamp': reset_ns - 5 * NS_PER_S,
                    'received_timestamp': reset_ns + 1_000_000}),
        # A teleop whose clock is 5 s ahead, received before the reset: an old command.
        ('ahead', {'source_timestamp': reset_ns + 5 * NS_PER_S,
                   'received_timestamp': reset_ns - 1_000_000}),
        ('in sync', {'source_timestamp': reset_ns + 2_000_000,
                     'received_timestamp': reset_ns + 2_000_000}),
    ]
    handled = []
    node = types.SimpleNamespace(
        MAX_TAKE=CommandIntake.MAX_TAKE, _reset_wall_ns=reset_ns, _received_ns=0,
        look_in_turn=lambda polls: None)
    node._polled = [(_Subscription(taken).take_message, object,
                     lambda msg, now_ns: handled.append((msg, now_ns)), node)]
    CommandIntake.take(node, 42)
    assert handled == [('behind', 42), ('in sync', 42)]
    assert node._received_ns == reset_ns + 2_000_000  # the last taken command's receive time


def _intake(engine):
    """Return a CommandIntake in front of ``engine`` (its node a stand-in) and its warnings."""
    intake = CommandIntake.__new__(CommandIntake)
    warnings = []
    intake._node = types.SimpleNamespace(lock=threading.Lock(),
                                         warn=lambda kind, text: warnings.append((kind, text)))
    intake._engine = engine
    intake._received_ns = intake.arrival_ns = intake._reset_wall_ns = 0
    intake._turn_warned, intake._cmd_topic = False, '/cmd_vel'
    return intake, warnings


def _twist(v, w, **extra):
    msg = Twist()
    msg.linear.x, msg.angular.z = float(v), float(w)
    for key, value in extra.items():
        part, axis = key.split('_')
        setattr(getattr(msg, part), axis, float(value))
    return msg


@pytest.mark.parametrize('bad', [
    _twist(math.nan, 0.0), _twist(0.1, math.inf), _twist(0.1, 0.0, linear_y=math.nan),
    _twist(0.1, 0.0, angular_x=-math.inf), _twist(0.1, 0.0, linear_z=math.nan),
    _twist(0.1, 0.0, angular_y=math.inf)])
def test_a_twist_with_nan_or_inf_in_any_field_is_rejected_and_the_held_one_drives_on(bad):
    """Was test_node_motion's DDS case (the stamped path keeps one in test_node_diff_drive)."""
    engine = TickEngine(RobotSpec(model='unicycle', cmd_vel_timeout=0.5))
    intake, warnings = _intake(engine)
    t0 = 10 * NS_PER_S
    intake._on_twist(_twist(0.2, 0.0), t0)
    assert engine.tick(t0).u_applied == [0.2, 0.0]
    intake._on_twist(bad, t0 + 20_000_000)
    result = engine.tick(t0 + 20_000_000)
    assert result.u_applied == [0.2, 0.0] and all(map(math.isfinite, result.state))
    assert result.state == pytest.approx([0.2 * 0.04, 0.0, 0.0], abs=1e-15)  # two steps
    assert (engine.counts.accepted, engine.counts.rejected) == (1, 1)
    assert [kind for kind, _ in warnings] == ['nan']
    assert 'NaN or Inf' in warnings[0][1] and '(rejected; 1 so far)' in warnings[0][1]


def test_a_stale_twist_stamped_is_dropped_counted_and_reported():
    """Was test_node_diff_drive's DDS case (the stamp's wiring stays there, live timeout)."""
    from geometry_msgs.msg import TwistStamped
    from robodyn_ros.node.diagnostics import robot_snapshot, status_message
    timeout = 0.5
    engine = TickEngine(RobotSpec(model='diff_drive', cmd_vel_timeout=timeout))
    intake, warnings = _intake(engine)
    t = 100 * NS_PER_S
    for k in range(5):  # stamped 4 timeouts ago, one per tick
        msg = TwistStamped()
        msg.twist.linear.x = 0.3
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(
            t - int(4 * timeout * NS_PER_S), NS_PER_S)
        intake._on_twist_stamped(msg, t)
        result = engine.tick(t)
        assert result.u_applied == [0.0, 0.0] and result.state == [0.0, 0.0, 0.0]
        t += 20_000_000
    assert (engine.counts.stale, engine.counts.rejected, engine.counts.accepted) == (5, 5, 0)
    assert [kind for kind, _ in warnings] == ['stale'] * 5
    assert 'stamped 2.000 s ago, older than cmd_vel_timeout (0.5 s)' in warnings[0][1]
    status = status_message('robodyn_sim', 'r', robot_snapshot(engine))
    values = {kv.key: kv.value for kv in status.values}
    assert (values['stale stamped commands'], values['commands rejected']) == ('5', '5')


def test_a_bicycle_asked_to_turn_in_place_warns_once_per_episode():
    engine = TickEngine(RobotSpec(model='bicycle', cmd_vel_timeout=0.0))
    intake, warnings = _intake(engine)
    t = NS_PER_S
    for _ in range(3):
        intake._on_twist(_twist(0.0, 0.5), t)
        result = engine.tick(t)
        t += 20_000_000
    assert result.state == [0.0, 0.0, 0.0] and result.u_applied == [0.0, 0.0]  # phi held
    assert [kind for kind, _ in warnings] == ['turn_in_place']
    assert 'a bicycle cannot turn in place' in warnings[0][1] and 'Nav2' in warnings[0][1]
    intake._on_twist(_twist(0.2, 0.5), t)  # driving and turning: nothing to say
    intake.mark_reset()  # a new episode: warned again
    intake._on_twist(_twist(0.0, -0.3), t)
    assert len(warnings) == 2
    for spec in (RobotSpec(model='bicycle', steering_input='angle'),  # steering at rest
                 RobotSpec(model='unicycle')):  # turns in place
        intake, warnings = _intake(TickEngine(spec))
        intake._on_twist(_twist(0.0, 0.5), t)
        assert warnings == []


class _Graph:
    """Stand-in node and helper node: cmd_vel's publishers, the intake's subscriptions."""

    def __init__(self):
        self.publishers, self.subscribed, self.lines = [], [], []

    def get_publishers_info_by_topic(self, topic):
        return [types.SimpleNamespace(node_namespace=ns, node_name=name,
                                      topic_type=f'geometry_msgs/msg/{kind}')
                for ns, name, kind in self.publishers]

    def resolve_topic_name(self, name):
        return name

    def create_subscription(self, msg_type, topic, callback, qos):
        self.subscribed.append(msg_type.__name__)
        return types.SimpleNamespace(msg_type=msg_type, handle=types.SimpleNamespace(
            take_message=f'take {msg_type.__name__}'))

    def destroy_subscription(self, sub):
        pass

    def warn(self, kind, text):
        self.lines.append(text)

    info = warn


def _typed_intake(cmd_vel_type):
    """Return a CommandIntake's cmd_vel type logic on ``_Graph`` stand-ins."""
    from geometry_msgs.msg import TwistStamped
    from robodyn_ros.node.intake import CMD_VEL_TYPES
    graph = _Graph()
    intake = CommandIntake.__new__(CommandIntake)
    intake._node = intake._cmd_node = graph
    intake._cmd_topic, intake._cmd_sub, intake._subs, intake._polled = '/cmd_vel', None, [], []
    intake._auto, intake._warned = cmd_vel_type == 'auto', set()
    intake._subscribe_cmd_vel(CMD_VEL_TYPES[cmd_vel_type])
    assert CMD_VEL_TYPES['stamped'] is TwistStamped
    return intake, graph


def test_auto_follows_the_publishers_type_and_keeps_the_first_of_both():
    from geometry_msgs.msg import TwistStamped
    intake, graph = _typed_intake('auto')
    intake._look(0)
    assert graph.subscribed == ['Twist'] and intake.not_taken == ''  # none: Twist
    graph.publishers = [('/', 'nav2', 'TwistStamped')]
    intake._look(0)
    assert graph.subscribed == ['Twist', 'TwistStamped'] and intake._subs == [intake._cmd_sub]
    # The poll entry taken each tick (shared with a fleet's list) changed in place.
    assert intake._polled == [['take TwistStamped', TwistStamped, intake._on_twist_stamped,
                               intake]]
    graph.publishers.append(('/ns', 'teleop', 'Twist'))  # both: the first kept, named
    for _ in range(2):
        intake._look(0)
    assert graph.subscribed == ['Twist', 'TwistStamped']
    assert intake.not_taken == '/ns/teleop (geometry_msgs/msg/Twist)'
    assert [line for line in graph.lines if 'not taken' in line] == [
        '/cmd_vel: node /ns/teleop publishes geometry_msgs/msg/Twist, which is not taken (this '
        'node takes geometry_msgs/msg/TwistStamped: publishers of both types: the first taken '
        'is kept); its commands are ignored']
    graph.publishers = [('/ns', 'teleop', 'Twist')]  # the first gone: the other followed
    intake._look(0)
    assert graph.subscribed[-1] == 'Twist' and intake.not_taken == ''
    assert intake.diagnostics() == {'cmd_vel type': 'Twist (auto)',
                                    'cmd_vel publishers not taken': 'none'}


def test_a_fleets_robots_look_in_turn_each_at_most_once_per_period(monkeypatch):
    from robodyn_ros.node import intake as intake_module
    from robodyn_ros.node.intake import LOOK_PERIOD_NS, LOOK_SPACING_NS
    now = [10 * LOOK_PERIOD_NS]  # [ns] the steady clock, stopped
    monkeypatch.setattr(intake_module.time, 'monotonic_ns', lambda: now[0])
    looked = []

    def robot(name, cmd_vel=True):
        intake = CommandIntake.__new__(CommandIntake)
        intake._cmd_poll, intake._next_look = ([] if cmd_vel else None), 0
        intake._look = lambda now_ns: (looked.append(name),
                                       setattr(intake, '_next_look', now_ns + LOOK_PERIOD_NS))
        return intake

    robots = [robot('a'), robot('b'), robot('car', cmd_vel=False), robot('c')]
    polls = [[None, None, None, r] for r in robots for _ in range(2)]  # two topics each
    first = robots[0]
    first._turn, first._turn_ns = 0, now[0] - 3 * LOOK_SPACING_NS
    first.look_in_turn(polls)  # three turns due: entries 1, 2, 3 (a, b, b)
    assert looked == ['a', 'b']
    first.look_in_turn(polls)  # no turn due
    now[0] += 100 * LOOK_SPACING_NS  # many due: one sweep of the list at most
    first.look_in_turn(polls)
    assert looked == ['a', 'b', 'c']  # a and b looked this period, car has no cmd_vel
    now[0] += LOOK_PERIOD_NS
    first.look_in_turn(polls)
    assert sorted(looked) == ['a', 'a', 'b', 'b', 'c', 'c']  # a period later: all again


def test_a_fleet_robots_status_warns_of_a_publisher_not_taken():
    from robodyn_ros.node.diagnostics import robot_snapshot, status_message
    engine = TickEngine(RobotSpec(model='diff_drive'))
    intake, graph = _typed_intake('stamped')
    graph.publishers = [('/', 'teleop', 'Twist')]
    intake._look(0)
    status = status_message('robodyn_sim', 'tb0', robot_snapshot(engine, intake.diagnostics()))
    assert (status.level, status.message) == (
        status.WARN, 'cmd_vel publishers of a type not taken: /teleop (geometry_msgs/msg/Twist)')
    graph.publishers = []
    intake._look(0)
    status = status_message('robodyn_sim', 'tb0', robot_snapshot(engine, intake.diagnostics()),
                            status)
    assert (status.level, status.message) == (status.OK, 'running')


def test_a_held_type_is_kept_and_the_other_publishers_named_once():
    intake, graph = _typed_intake('twist')
    graph.publishers = [('/', 'nav2', 'TwistStamped')]
    for _ in range(3):
        intake._look(0)
    assert graph.subscribed == ['Twist'] and len(graph.lines) == 1
    assert 'node /nav2 publishes geometry_msgs/msg/TwistStamped' in graph.lines[0]
    assert 'cmd_vel_type twist' in graph.lines[0]
    assert intake.diagnostics()['cmd_vel publishers not taken'] == \
        '/nav2 (geometry_msgs/msg/TwistStamped)'


def test_one_robot_and_a_fleet_robot_warn_of_a_refused_step_in_the_same_words():
    """``warn_step``: the collision and refusal lines of SimNode.tick and NodeFleet.tick."""
    import numpy as np
    from robodyn_ros.core import CoreError, OccupancyGrid
    from robodyn_ros.node.diagnostics import warn_step
    occupied = np.zeros((40, 40), dtype=bool)
    occupied[:, 20:] = True  # x >= 1.0 m occupied
    engine = TickEngine(RobotSpec(model='unicycle', cmd_vel_timeout=0.0, footprint_radius=0.2,
                                  x0=(0.8, 0.25, 0.0)))
    engine.set_grid(OccupancyGrid(occupied, 0.05, (0.0, -1.0, 0.0)))
    engine.offer_twist(0.3, 0.0, NS_PER_S)
    result = engine.tick(NS_PER_S + 20_000_000)  # 0.8 + 0.006 + 0.2 > 1.0: not taken
    assert result.blocked and result.state == [0.8, 0.25, 0.0]
    node = types.SimpleNamespace(lines=[])
    node.warn = lambda kind, text: node.lines.append((kind, text))
    warn_step(node, result, 1)
    warn_step(node, result._replace(refusal=CoreError('u out of domain'), blocked=False), 1,
              'tb0')
    warn_step(node, result, 7, 'tb0')
    warn_step(node, result._replace(blocked=False), 7, 'tb0')  # nothing to say
    assert node.lines == [
        ('collision', 'collision: the footprint would hit the map at x=0.800 y=0.250; step not '
                      'taken (1 so far)'),
        ('step tb0', 'tb0: command not applied: u out of domain'),
        ('collision tb0', 'tb0: collision: the footprint would hit the map or another robot at '
                          'x=0.800 y=0.250; step not taken (7 so far)')]


def test_the_log_throttle_lets_one_line_per_period_per_kind_and_counts_the_rest():
    from robodyn_ros.node.diagnostics import Throttle
    throttle = Throttle(2.0)
    assert throttle.due('resets', 10.0) == (0, 0.0)
    assert throttle.due('resets', 11.0) is None and throttle.due('resets', 11.99) is None
    assert throttle.due('teleports', 11.5) == (0, 0.0)  # kinds are apart
    assert throttle.due('resets', 12.0) == (2, 2.0)  # 2 s after the last line: due again
    assert throttle.due('resets', 13.0) is None
    assert throttle.due('resets', 14.5) == (1, 2.5)
