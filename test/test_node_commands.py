"""
How the node holds and filters commands, without DDS: CommandHold and the ~/reset filter.

The hold is the core's ``CommandHold`` (the node and the offline replay share it); the filter
is ``CommandIntake.take`` run on stand-in subscriptions that hand out (message, info)
pairs as rclpy's ``take_message`` does.
"""

import types

from robodyn_ros.core import CommandHold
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
        _polled=[(_Subscription(taken), lambda msg, now_ns: handled.append((msg, now_ns)))])
    CommandIntake.take(node, 42)
    assert handled == [('behind', 42), ('in sync', 42)]
    assert node._received_ns == reset_ns + 2_000_000  # the last taken command's receive time
