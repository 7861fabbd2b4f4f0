"""
drive: publish scripted commands so bags can be made without a keyboard.

    drive --profile figure-eight --linear 0.2 --radius 0.5 --rate 50 --duration 20
    drive --file commands.txt --type stamped
    drive --profile circle --type wheels

Profiles give a body twist (linear.x [m/s], angular.z [rad/s]) as a function of the time t
since the first command:

- ``constant``: (v, w) throughout.
- ``circle``: (v, v / radius).
- ``figure-eight``: one full circle of radius R to the left, then one to the right, repeated.
- ``square``: straight for side / v, then turn in place by pi/2 at w, repeated.
- ``step``: zero until --step-time, then (v, w).
- ``ramp``: (v, w) scaled by min(t / --ramp-time, 1).
- ``slalom``: (v, w sin(2 pi t / --period)).

``--file`` reads timed commands instead: one ``t a b`` per line (seconds since start; ``a b`` is
``linear.x angular.z``, or ``left right`` [rad/s] with ``--type wheels``), ``#`` comments; each
line holds until the next, the last until --duration (default: its own time + 1/rate).

``--type`` picks geometry_msgs/Twist (default), TwistStamped (stamped now) or wheel speeds
(std_msgs/Float64MultiArray [left, right] rad/s on ``wheel_speeds``; profiles go through the
core's inverse wheel kinematics with --wheel-radius / --wheel-separation) or
ackermann_msgs/AckermannDriveStamped (stamped now, on ``ackermann_cmd``: the profile's two
values are drive.speed [m/s] and drive.steering_angle [rad]). At the end a zero
command is sent. It first waits (up to --wait-subscribers, default 5 s) for
--min-subscribers subscribers, then --start-delay (0.5 s) for their side of discovery, so
the first commands are neither lost nor delayed.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
import math
from pathlib import Path
import sys
import time

from geometry_msgs.msg import Twist, TwistStamped
import rclpy
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray

from .cmdline import init_rclpy, split_ros_args, stop_on_signals
from ..core.commands import twist_to_input
from ..core.errors import CoreError
from ..core.models import get_model, resolve_params

PROFILES = ('constant', 'circle', 'figure-eight', 'square', 'step', 'ramp', 'slalom')
TYPES = ('twist', 'stamped', 'wheels', 'ackermann')
STAMPED = ('stamped', 'ackermann')  # the kinds whose messages carry a header stamp
DEFAULT_TOPICS = {'wheels': 'wheel_speeds', 'ackermann': 'ackermann_cmd'}  # else cmd_vel

Profile = Callable[[float], tuple[float, float]]


class DriveError(ValueError):
    """A bad option or command file; printed as one line, exit code 2."""


def _ackermann_type() -> type:
    """Return AckermannDriveStamped; DriveError where ackermann_msgs does not import."""
    try:
        from ackermann_msgs.msg import AckermannDriveStamped
    except ImportError:
        raise DriveError('--type ackermann needs ackermann_msgs, which is not importable here '
                         '(./robodyn setup builds it where cmake and a C++ compiler are '
                         'installed)') from None
    return AckermannDriveStamped


def make_profile(name: str, *, linear: float, angular: float, radius: float, side: float,
                 step_time: float, ramp_time: float, period: float) -> Profile:
    """Return ``f(t) -> (linear_x, angular_z)`` for a named profile."""
    if name == 'constant':
        return lambda t: (linear, angular)
    if name == 'circle':
        if radius == 0.0:
            raise DriveError('--radius must not be 0 for the circle')
        return lambda t: (linear, linear / radius)
    if name == 'figure-eight':
        if radius == 0.0 or linear == 0.0:
            raise DriveError('--radius and --linear must not be 0 for the figure-eight')
        loop = 2.0 * math.pi * abs(radius / linear)  # [s] per circle
        turn = linear / radius
        return lambda t: (linear, turn if (t // loop) % 2 == 0 else -turn)
    if name == 'square':
        if linear == 0.0 or angular == 0.0:
            raise DriveError('--linear and --angular must not be 0 for the square')
        straight = abs(side / linear)
        turning = 0.5 * math.pi / abs(angular)

        def square(t: float) -> tuple[float, float]:
            phase = t % (straight + turning)
            return (linear, 0.0) if phase < straight else (0.0, angular)
        return square
    if name == 'step':
        return lambda t: (linear, angular) if t >= step_time else (0.0, 0.0)
    if name == 'ramp':
        if ramp_time <= 0.0:
            raise DriveError('--ramp-time must be > 0')
        return lambda t: (linear * min(t / ramp_time, 1.0), angular * min(t / ramp_time, 1.0))
    if name == 'slalom':
        if period <= 0.0:
            raise DriveError('--period must be > 0')
        return lambda t: (linear, angular * math.sin(2.0 * math.pi * t / period))
    raise DriveError(f'unknown profile {name!r}; choose one of {", ".join(PROFILES)}')


def load_command_file(path: str) -> list[tuple[float, float, float]]:
    """
    Read ``t a b`` lines (seconds since start, two values), sorted by t.

    :raises DriveError: unreadable file, a malformed line or times going backwards.
    """
    try:
        text = Path(path).read_text()
    except OSError as err:
        raise DriveError(f'{path}: cannot read command file: {err.strerror}') from None
    rows: list[tuple[float, float, float]] = []
    for number, line in enumerate(text.splitlines(), start=1):
        line = line.split('#', 1)[0].replace(',', ' ').strip()
        if not line:
            continue
        fields = line.split()
        try:
            values = [float(f) for f in fields]
        except ValueError:
            values = []
        if len(values) != 3 or not all(math.isfinite(v) for v in values):
            raise DriveError(f'{path}:{number}: expected "t a b" (three finite numbers), got '
                             f'{line!r}')
        if rows and values[0] < rows[-1][0]:
            raise DriveError(f'{path}:{number}: time {values[0]} is before the previous line')
        rows.append((values[0], values[1], values[2]))
    if not rows:
        raise DriveError(f'{path}: no commands in file')
    return rows


def file_profile(rows: list[tuple[float, float, float]]) -> Profile:
    """Return a profile holding each row's values from its time to the next row's."""
    times = [r[0] for r in rows]

    def held(t: float) -> tuple[float, float]:
        index = 0
        lo, hi = 0, len(times)
        while lo < hi:  # last row with time <= t
            mid = (lo + hi) // 2
            if times[mid] <= t:
                lo = mid + 1
            else:
                hi = mid
        index = lo - 1
        if index < 0:
            return 0.0, 0.0
        return rows[index][1], rows[index][2]
    return held


class Driver(Node):
    """Publishes one command per period from a profile, then a zero command."""

    def __init__(self, profile: Profile, *, kind: str, topic: str, rate: float,
                 duration: float, wheel_params: dict[str, float], values_are_wheels: bool,
                 wait_subscribers: float, min_subscribers: int = 1,
                 start_delay: float = 0.5) -> None:
        """Create the publisher and the timer."""
        super().__init__('robodyn_drive')
        self.profile = profile
        self.kind = kind
        self.duration = duration
        self.wheel_params = wheel_params
        self.values_are_wheels = values_are_wheels
        self.wait_subscribers = wait_subscribers
        self.min_subscribers = min_subscribers
        self.start_delay = start_delay
        self.matched_at: float | None = None
        msg_type = _ackermann_type() if kind == 'ackermann' else \
            {'twist': Twist, 'stamped': TwistStamped, 'wheels': Float64MultiArray}[kind]
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.publisher = self.create_publisher(msg_type, topic, qos)
        self.t_start: float | None = None
        self.created = time.monotonic()
        self.done = False
        self.sent = 0
        self.timer = self.create_timer(1.0 / rate, self._on_timer)

    def _message(self, a: float, b: float, stamp: object) -> object:
        if self.kind == 'wheels':
            if self.values_are_wheels:
                left, right = a, b
            else:
                right, left = (float(c) for c in twist_to_input(
                    'diff_drive', a, b, self.wheel_params, None, None))
            return Float64MultiArray(data=[left, right])
        if self.kind == 'ackermann':
            cmd = _ackermann_type()()
            cmd.header.stamp = stamp
            cmd.drive.speed, cmd.drive.steering_angle = float(a), float(b)
            return cmd
        twist = Twist()
        twist.linear.x = float(a)
        twist.angular.z = float(b)
        if self.kind == 'twist':
            return twist
        msg = TwistStamped()
        msg.header.stamp = stamp
        msg.twist = twist
        return msg

    def _on_timer(self) -> None:
        if self.done:
            return
        now = time.monotonic()
        # The stamp is read with the profile's time: a slow first tick (its log line) must not
        # put the later stamps closer to the first than the profile's times are. Only the
        # stamped kinds carry one.
        stamp = self.get_clock().now().to_msg() if self.kind in STAMPED else None
        if self.t_start is None:
            if self.matched_at is None:
                if self.publisher.get_subscription_count() < self.min_subscribers and \
                        now - self.created < self.wait_subscribers:
                    return
                self.matched_at = now
            # Discovery completes on the subscriber's side a little later; a reliable reader
            # drops samples of a writer it has not matched yet, so give it start_delay.
            if now - self.matched_at < self.start_delay:
                return
            self.t_start = now
            self.get_logger().info(
                f'sending on {self.publisher.topic_name} for {self.duration:g} s')
        t = now - self.t_start
        if t >= self.duration:
            self.publisher.publish(self._message(0.0, 0.0, stamp))
            self.done = True
            return
        self.publisher.publish(self._message(*self.profile(t), stamp))
        self.sent += 1


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser."""
    parser = argparse.ArgumentParser(
        prog='drive', description='Publish scripted cmd_vel or wheel-speed commands.',
        epilog='Profiles: ' + ', '.join(PROFILES) + '. See the module docstring for shapes.')
    source = parser.add_mutually_exclusive_group()
    source.add_argument('--profile', choices=PROFILES, default='constant')
    source.add_argument('--file', metavar='PATH', help='timed commands, "t a b" per line')
    parser.add_argument('--type', dest='kind', choices=TYPES, default='twist',
                        help='Twist, TwistStamped or wheel speeds (default: twist)')
    parser.add_argument('--topic', help='default: cmd_vel, or wheel_speeds for --type wheels')
    parser.add_argument('--linear', type=float, default=0.2, help='v [m/s] (default 0.2)')
    parser.add_argument('--angular', type=float, default=0.5, help='w [rad/s] (default 0.5)')
    parser.add_argument('--radius', type=float, default=0.5, help='circle radius [m]')
    parser.add_argument('--side', type=float, default=1.0, help='square side [m]')
    parser.add_argument('--step-time', type=float, default=1.0, help='step time [s]')
    parser.add_argument('--ramp-time', type=float, default=2.0, help='ramp time [s]')
    parser.add_argument('--period', type=float, default=4.0, help='slalom period [s]')
    parser.add_argument('--rate', type=float, default=50.0, help='publish rate [Hz]')
    parser.add_argument('--duration', type=float, help='seconds (default 10; a file: its end)')
    wheels = get_model('diff_drive').param_defaults  # sim_node's defaults too
    parser.add_argument('--wheel-radius', type=float, default=wheels['wheel_radius'],
                        help='[m] for wheels')
    parser.add_argument('--wheel-separation', type=float, default=wheels['wheel_separation'],
                        help='[m] for wheels')
    parser.add_argument('--wait-subscribers', type=float, default=5.0, metavar='S',
                        help='wait up to S seconds for a subscriber before starting')
    parser.add_argument('--min-subscribers', type=int, default=1, metavar='N',
                        help='subscribers to wait for (e.g. 2: sim_node and a recorder)')
    parser.add_argument('--start-delay', type=float, default=0.5, metavar='S',
                        help='then wait S more seconds for discovery to settle (default 0.5)')
    return parser


def main(args: list[str] | None = None) -> int:
    """Entry point: ``drive [options] [--ros-args ...]``."""
    argv, ros_args = split_ros_args(list(sys.argv[1:] if args is None else args))
    opts = build_parser().parse_args(argv)
    try:
        if not (opts.rate > 0.0 and math.isfinite(opts.rate)):
            raise DriveError('--rate must be > 0')
        if opts.file:
            rows = load_command_file(opts.file)
            profile = file_profile(rows)
            duration = opts.duration if opts.duration is not None \
                else rows[-1][0] + 1.0 / opts.rate
        else:
            profile = make_profile(opts.profile, linear=opts.linear, angular=opts.angular,
                                   radius=opts.radius, side=opts.side,
                                   step_time=opts.step_time, ramp_time=opts.ramp_time,
                                   period=opts.period)
            duration = opts.duration if opts.duration is not None else 10.0
        if not duration > 0.0:
            raise DriveError('--duration must be > 0')
        try:
            wheel_params = resolve_params('diff_drive', {
                'wheel_radius': opts.wheel_radius, 'wheel_separation': opts.wheel_separation})
        except CoreError as err:
            raise DriveError(f'--wheel-radius / --wheel-separation: {err}') from None
        if opts.kind == 'ackermann':
            _ackermann_type()
    except DriveError as err:
        print(f'drive: error: {err}', file=sys.stderr)
        return 2
    topic = opts.topic or DEFAULT_TOPICS.get(opts.kind, 'cmd_vel')
    stop = stop_on_signals()
    reason = init_rclpy(['drive'] + ros_args)
    if reason is not None:
        print(f'drive: error: invalid --ros-args: {reason}', file=sys.stderr)
        return 2
    if stop.is_set():  # a signal during the imports or rclpy's start
        rclpy.try_shutdown()
        return 0
    node = None
    try:
        node = Driver(profile, kind=opts.kind, topic=topic, rate=opts.rate,
                      duration=duration, wheel_params=wheel_params,
                      values_are_wheels=bool(opts.file) and opts.kind == 'wheels',
                      wait_subscribers=opts.wait_subscribers,
                      min_subscribers=opts.min_subscribers, start_delay=opts.start_delay)
        wake = node.create_guard_condition(lambda: None)  # ends the wait on a stop signal
        with stop.waking(wake.trigger):
            while not stop.is_set() and not node.done:
                rclpy.spin_once(node, timeout_sec=0.1)
        if node.done:
            # The last (zero) command must reach the subscribers before the process goes.
            node.publisher.wait_for_all_acked(Duration(seconds=1.0))
            node.get_logger().info(f'sent {node.sent} commands on {topic} over {duration:g} s')
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
