"""
sim_node: cmd_vel or wheel speeds in, Odometry, PoseStamped, joint_states out at a fixed rate.

The node converts messages and drives the core; every equation is in ``robodyn_ros.core``
(Twist mapping ``core.commands``, stepping ``core.simulator.Simulator``, command timeout
``core.simulator.CommandHold``, body twist ``core.models.body_velocity_scalar``, wheel rates
``core.commands.wheel_rates``).

The tick seam (shared with the simulated-time driver of ``robodyn_ros/node/timing.py``):

- WHAT a tick does is ``SimNode.tick(stamp)``: take the latest accepted command (its timeout
  evaluated at ``stamp``, in the node's clock), map and limit it, step the simulator by exactly
  ``dt = 1 / publish_rate``, and publish odom, pose, joint_states, cmd_vel_applied and TF, all
  stamped ``stamp``. The state published at ``stamp`` is the state at the END of the step that
  ``stamp`` closes. ``tick`` is thread-safe against the subscription, service and parameter
  callbacks (one lock) and never blocks on the executor, so a driver may call it from any
  thread, from a timer, a /clock callback or a service.
- WHEN to tick is a driver: an object with ``start()`` and ``stop()`` created by
  ``make_driver(node)``. The wall-clock default, ``WallRateDriver``, is a dedicated thread
  sleeping to absolute deadlines ``m0 + k dt`` on the monotonic clock (a late wake-up does not
  shift later ticks: no drift, no dropped ticks); stamps are ``t0 + k * dt`` in the node's
  clock (t0 = start), so consecutive stamps differ by exactly dt. More than
  ``MAX_LAG_TICKS`` behind (a suspended process), it skips ahead instead of bursting and
  counts the skip in diagnostics. ``TimerDriver`` does the same from a steady-clock timer in
  the executor (``ROBODYN_TICK_DRIVER=timer``, kept for bench_node.py's comparison: the
  thread costs less CPU per tick because no wait set is rebuilt per tick).
- Commands (cmd_vel, wheel_speeds) are not executor callbacks: ``tick`` takes them itself
  from subscriptions on a helper node no executor spins, at most ``MAX_TAKE`` per topic, so a
  flood costs a bounded amount per tick and cannot starve the stepping.

``make_driver`` is the one place that chooses a driver; the simulated-time work extends it
(``publish_clock``, ``real_time_factor``, external /clock, step service), whose parameters are
already declared in the one parameter table (``robodyn_ros/node/params.py``).
"""

from __future__ import annotations

import math
import os
import sys
import threading
import time
from typing import Any, Protocol

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.time import Time
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from .cmdline import init_rclpy, stop_on_signals
from .convert import all_finite, pose_fields, twist_fields
from .params import (build_config, check_value, MAX_POSITION, ParamError, PARAMETERS,
                     rclpy_refusal, SimConfig, SPECS, wrong_type)
from .patched import PatchedMessage
from .timing import make_sim_time_driver
from ..core.commands import wheel_rates
from ..core.engine import TickEngine
from ..core.errors import CoreError
from ..core.frames import quaternion_to_yaw, yaw_to_quaternion
from ..core.simulator import tick_period_ns

NODE_NAME = 'robodyn_sim'
QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
SERVICE_QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
#: tf2_ros's TransformBroadcaster QoS (DynamicBroadcasterQoS): reliable, keep-last 100, volatile.
TF_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)

_WARN_PERIOD = 2.0  # [s] between repeated warnings of the same kind
# Per-tick fields of the serialised messages (PatchedMessage): the header stamp, a pose.
_STAMP_FIELDS = (('header.stamp.sec', 'i'), ('header.stamp.nanosec', 'I'))


def _pose_fields(prefix: str) -> tuple[tuple[str, str], ...]:
    """Return the position x, y and orientation x, y, z, w fields of a Pose at ``prefix``."""
    return tuple((prefix + name, 'd') for name in ('position.x', 'position.y', 'orientation.x',
                                                   'orientation.y', 'orientation.z',
                                                   'orientation.w'))


class Driver(Protocol):
    """Decides when the node ticks (see the module docstring)."""

    def start(self) -> None:
        """Begin calling ``node.tick(stamp)``."""

    def stop(self) -> None:
        """Stop ticking and release resources; idempotent."""


def _ackermann_type() -> Any:
    """
    Return ackermann_msgs/AckermannDriveStamped.

    :raises ParamError: ackermann_msgs does not import (command_type: ackermann needs it).
    """
    try:
        from ackermann_msgs.msg import AckermannDriveStamped
    except ImportError:
        raise ParamError("parameter 'command_type': 'ackermann' needs ackermann_msgs, which is "
                         'not importable here (./robodyn setup builds it where cmake and a C++ '
                         'compiler are installed; on a ROS install: the ackermann_msgs package); '
                         'allowed here: twist') from None
    return AckermannDriveStamped


def _as_declared_type(spec: Any, param: Parameter) -> Parameter:
    """Return ``param``, with an integer (array) given for a double (array) row made double."""
    if spec.type_ == Parameter.Type.DOUBLE.value and param.type_ == Parameter.Type.INTEGER:
        return Parameter(spec.name, Parameter.Type.DOUBLE, float(param.value))
    if spec.type_ == Parameter.Type.DOUBLE_ARRAY.value and \
            param.type_ == Parameter.Type.INTEGER_ARRAY:
        return Parameter(spec.name, Parameter.Type.DOUBLE_ARRAY, [float(v) for v in param.value])
    return param


def _declare_all(node: Node) -> dict[str, Any]:
    """
    Declare every row of the table once; return the values in effect.

    An integer given for a double parameter (``publish_rate: 100``) is taken as that double.
    Raises ParamError with a one-line reason for a value of the wrong type or out of range.
    """
    overrides = getattr(node, '_parameter_overrides', {})
    for spec in PARAMETERS:
        override = overrides.get(spec.name)
        if override is None:
            continue
        value = override.value
        overrides[spec.name] = _as_declared_type(spec, override)
        if overrides[spec.name].type_.value != spec.type_:
            raise wrong_type(spec.name, spec.type_, value)
        check_value(spec, overrides[spec.name].value)
    values = {}
    for spec in PARAMETERS:
        try:
            param = node.declare_parameter(spec.name, spec.default_value(), spec.descriptor())
        except ParameterException as exc:
            raise ParamError(f'parameter {spec.name!r}: {exc}') from None
        if param.type_ == Parameter.Type.NOT_SET:
            # Declared by type alone (an empty array): give it its (empty) value, so that
            # GetParameters, `ros2 param get` and `ros2 param dump` can read it.
            param = Parameter(spec.name, Parameter.Type(spec.type_), spec.declared_value(None))
            node.set_parameters([param])
        values[spec.name] = spec.declared_value(param.value)
    known = set(SPECS) | {'use_sim_time', 'start_type_description_service'}
    unknown = sorted(n for n in overrides if n not in known and not n.startswith('qos_'))
    if unknown:
        node.get_logger().warning(f'ignoring unknown parameter(s): {", ".join(unknown)}')
    return values


class SimNode(Node):
    """The simulator node: subscriptions, services and parameters around ``tick``."""

    MAX_TAKE = 50  # commands taken per topic and tick (the DDS queue holds the last 10)

    def __init__(self, **kwargs: Any) -> None:
        """
        Declare parameters, validate them, build the simulator and the ROS interfaces.

        :raises ParamError: an invalid parameter (the message names it and what is allowed).
        """
        try:
            super().__init__(NODE_NAME, **kwargs)
        except ParameterException as exc:  # rclpy's own parameters (use_sim_time ...)
            raise rclpy_refusal(exc) from None
        self._lock = threading.Lock()
        self.skipped_ticks = 0  # ticks a driver skipped (diagnostics)
        self.config: SimConfig = build_config(_declare_all(self), self.get_namespace())
        cfg = self.config
        try:
            self.engine = TickEngine(cfg.robot)
        except CoreError as exc:
            raise ParamError(str(exc)) from None
        self._wheel_angle = [0.0, 0.0]  # [rad] left, right
        self._reset_wall_ns = 0  # [ns, system clock] of the last ~/reset or initialpose
        self._last_warn: dict[str, float] = {}
        self._last_info: dict[str, list] = {}  # kind -> [time logged, events not logged since]
        self._lateness: list[int] = []  # [ns] per tick since the last diagnostics
        self._received_ns = 0  # [ns, system clock] middleware receive time of the command
        self._cmd_arrival = 0  # [ns, system clock] arrival of the oldest unused command
        self._cmd_latency: list[int] = []  # [ns] arrival -> first tick applying it

        self._odom_pub = self.create_publisher(Odometry, 'odom', QOS)
        self._pose_pub = self.create_publisher(PoseStamped, 'pose', QOS)
        self._joint_pub = self.create_publisher(JointState, 'joint_states', QOS)
        self._applied_pub = self.create_publisher(TwistStamped, 'cmd_vel_applied', QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, 'diagnostics', QOS)
        self._joints = JointState()
        # One stamp object shared by joint_states and TF (a message field holds a reference).
        self._stamp = self._joints.header.stamp
        self._tf = None
        self._tf_msg = None
        self._apply_output_config(cfg)
        if cfg.enable_odom_tf:
            self._setup_tf()

        # Commands are taken by the tick itself (see _take_commands), from subscriptions on a
        # helper node that no executor spins: a flood of commands costs a bounded amount per
        # tick and never competes with the tick for the executor or the GIL.
        self._cmd_node = Node(f'{self.get_name()}_commands', namespace=self.get_namespace(),
                              context=self.context, use_global_arguments=False,
                              enable_rosout=False, start_parameter_services=False)
        self._polled = []
        if cfg.command_type == 'ackermann':
            self._poll(_ackermann_type(), 'ackermann_cmd', self._on_ackermann)
        elif cfg.cmd_vel_stamped:
            self._poll(TwistStamped, 'cmd_vel', self._on_twist_stamped)
        else:
            self._poll(Twist, 'cmd_vel', self._on_twist)
        if cfg.robot.model == 'diff_drive':
            self._poll(Float64MultiArray, 'wheel_speeds', self._on_wheels)
        self.create_subscription(PoseWithCovarianceStamped, 'initialpose', self._on_initialpose,
                                 QOS)
        # A queue for every request: a flood of calls is answered in full, none dropped.
        self.create_service(Trigger, '~/reset', self._on_reset, qos_profile=SERVICE_QOS)
        # `ros2 param set ... wheel_radius 1` sends an integer: take it as the double it names
        # (rclpy's type check runs before the on-set callback, so convert before that).
        self.add_pre_set_parameters_callback(
            lambda params: [_as_declared_type(SPECS[p.name], p) if p.name in SPECS else p
                            for p in params])
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._diag_last = (time.monotonic(), 0)
        self.create_timer(1.0, self._publish_diagnostics, clock=self._steady)
        robot = cfg.robot
        self.get_logger().info(
            f'{robot.model} ({robot.method}) at {robot.publish_rate:g} Hz, frames '
            f'{robot.odom_frame_id} -> {robot.base_frame_id}, ' + (
                'ackermann_cmd as AckermannDriveStamped' if cfg.command_type == 'ackermann'
                else f'cmd_vel as {"TwistStamped" if cfg.cmd_vel_stamped else "Twist"}'))

    # --- configuration ---------------------------------------------------------------------

    def _setup_tf(self) -> None:
        """Publish the odom -> base transform on /tf ourselves, as tf2_ros's broadcaster does."""
        try:
            from tf2_msgs.msg import TFMessage
        except ImportError:
            self.get_logger().info('tf2_msgs is not importable here: the odom -> base TF is not '
                                   'published (enable_odom_tf has no effect; ./robodyn setup '
                                   'builds tf2_msgs where cmake and a C++ compiler are '
                                   'installed); odom, pose and joint_states are published as '
                                   'usual')
            return
        from geometry_msgs.msg import TransformStamped
        self._tf_msg = TransformStamped()
        self._tf_msg.header.stamp = self._stamp
        self._tf_msg.transform.rotation.w = 1.0
        # The message holds a reference to the reused transform: a tick writes the transform.
        self._tf_batch = TFMessage(transforms=[self._tf_msg])
        self._tf = self.create_publisher(TFMessage, '/tf', TF_QOS)
        self._set_tf_frames(self.config)

    def _apply_output_config(self, cfg: SimConfig) -> None:
        """
        Write the config's constant fields into the reused messages.

        Odometry, PoseStamped and cmd_vel_applied are serialised here, once per configuration,
        with the config's frame ids and covariances (``PatchedMessage``); a tick only writes
        its stamp, pose and twist into those bytes. New objects each time, swapped in whole,
        so a tick in progress publishes the old configuration or the new one, never a mix.
        """
        odom = Odometry()
        odom.header.frame_id = cfg.robot.odom_frame_id
        odom.child_frame_id = cfg.robot.base_frame_id
        odom.pose.covariance = list(cfg.pose_covariance)
        odom.twist.covariance = list(cfg.twist_covariance)
        pose = PoseStamped()
        pose.header.frame_id = cfg.robot.odom_frame_id
        applied = TwistStamped()
        applied.header.frame_id = cfg.robot.base_frame_id
        self._odom = PatchedMessage(odom, _STAMP_FIELDS + _pose_fields('pose.pose.') + (
            ('twist.twist.linear.x', 'd'), ('twist.twist.linear.y', 'd'),
            ('twist.twist.angular.z', 'd')))
        self._pose = PatchedMessage(pose, _STAMP_FIELDS + _pose_fields('pose.'))
        self._applied = PatchedMessage(applied, _STAMP_FIELDS + tuple(
            (f'twist.{name}', 'd') for name in ('linear.x', 'linear.y', 'linear.z', 'angular.x',
                                                'angular.y', 'angular.z')))
        self._joints.name = list(cfg.joint_names)
        self._set_tf_frames(cfg)

    def _set_tf_frames(self, cfg: SimConfig) -> None:
        """Write the frame ids into the reused transform (once per configuration)."""
        if self._tf_msg is not None:
            self._tf_msg.header.frame_id = cfg.robot.odom_frame_id
            self._tf_msg.child_frame_id = cfg.robot.base_frame_id

    def set_parameters_atomically(self, parameter_list: list[Parameter]
                                  ) -> SetParametersResult:
        """
        Refuse a set of an undeclared parameter naming it (the parameter services call this).

        rclpy's own refusal reads "undeclared parameter(s): []" (it lists an exhausted
        generator); this one names the parameters and points at the declared ones.
        """
        unknown = [p.name for p in parameter_list if not self.has_parameter(p.name)]
        if unknown:
            return SetParametersResult(
                successful=False,
                reason=f'undeclared parameter(s): {", ".join(unknown)}; allowed: the '
                       f'parameters this node declares (ros2 param list)')
        return super().set_parameters_atomically(parameter_list)

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Validate a live change as a whole; apply it at the next tick or refuse it all."""
        values = dict(self.config.values)
        for param in params:
            spec = SPECS.get(param.name)
            if spec is None:
                continue
            values[param.name] = param.value
        try:
            cfg = build_config(values, self.get_namespace())
        except ParamError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        with self._lock:
            try:
                self.engine.reconfigure(cfg.robot)
            except CoreError as exc:  # build_config ran the same checks; defensive only
                return SetParametersResult(successful=False, reason=str(exc))
            self.config = cfg
            self._apply_output_config(cfg)
        return SetParametersResult(successful=True)

    # --- inputs ------------------------------------------------------------------------------

    def _poll(self, msg_type: Any, name: str, handler: Any) -> None:
        """Subscribe on the helper node to this node's resolved (remapped) topic name."""
        topic = self.resolve_topic_name(name)
        sub = self._cmd_node.create_subscription(msg_type, topic, lambda _msg: None, QOS)
        self._polled.append((sub, handler))

    def _take_commands(self, now_ns: int) -> None:
        """
        Take every command waiting (at most MAX_TAKE per topic) and handle it in order.

        ``now_ns`` is the stamp of the tick taking them: an unstamped command counts as
        accepted at that stamp (so the timeout and the staleness of stamped commands are
        measured in tick stamps, whichever clock drives the ticks).

        Commands received before the last ~/reset or initialpose but not yet taken are
        discarded: the reset leaves the robot at rest. "Received" is the middleware's receive
        timestamp, taken on this machine's system clock like the reset time, so a sender's
        clock skew cannot drop (or keep) commands; a command still in flight at the reset is
        taken as sent after it.
        """
        for sub, handler in self._polled:
            for _ in range(self.MAX_TAKE):
                taken = sub.handle.take_message(sub.msg_type, False)
                if taken is None:
                    break
                msg, info = taken
                received = info.get('received_timestamp', 0) or time.time_ns()
                if received < self._reset_wall_ns:
                    continue
                self._received_ns = received
                handler(msg, now_ns)

    def destroy_node(self) -> None:
        """Destroy the helper node too."""
        self._cmd_node.destroy_node()
        super().destroy_node()

    def _info(self, kind: str, text: str) -> None:
        """
        Log an INFO line at most once per _WARN_PERIOD per kind; the next says how many not.

        For events a user may repeat at any rate (teleports, resets): a flood of them costs
        one line per period, not one per event (each line is a write to the terminal).
        """
        now = time.monotonic()
        last = self._last_info.get(kind)
        if last is not None and now - last[0] < _WARN_PERIOD:
            last[1] += 1
            return
        if last is not None and last[1]:
            text += f' ({last[1]} more {kind} in the {now - last[0]:.1f} s before, not logged)'
        self._last_info[kind] = [now, 0]
        self.get_logger().info(text)

    def _warn(self, kind: str, text: str) -> None:
        """Log a warning at most once per _WARN_PERIOD per kind."""
        now = time.monotonic()
        if now - self._last_warn.get(kind, -math.inf) >= _WARN_PERIOD:
            self._last_warn[kind] = now
            self.get_logger().warning(text)

    def _reject(self, kind: str, text: str) -> None:
        """Count a command this node refused itself (the engine counts its own) and warn."""
        with self._lock:
            self.engine.counts.rejected += 1
        self._refused(kind, text)

    def _refused(self, kind: str, text: str) -> None:
        self._warn(kind, f'{text} (rejected; {self.engine.counts.rejected} so far)')

    def _offer(self, topic: str, offer: Any, *args: Any) -> None:
        """Hand a command to the engine (``offer(*args)``); warn about a refusal."""
        with self._lock:
            fresh = self.engine.fresh
            refusal = offer(*args)
            if refusal is None and not fresh:
                self._cmd_arrival = self._received_ns
        if refusal is not None:
            self._refused('nan' if refusal.kind == 'non_finite' else refusal.kind,
                          f'{topic} {refusal.text}')

    def _on_twist(self, msg: Twist, now_ns: int) -> None:
        if not all_finite(twist_fields(msg)):
            self._reject('nan', f'cmd_vel with a NaN or Inf field: {twist_fields(msg)}')
            return
        self._offer('cmd_vel', self.engine.offer_twist, msg.linear.x, msg.angular.z, now_ns)

    def _on_twist_stamped(self, msg: TwistStamped, now_ns: int) -> None:
        if not all_finite(twist_fields(msg.twist)):
            self._reject('nan', f'cmd_vel with a NaN or Inf field: {twist_fields(msg.twist)}')
            return
        stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        self._offer('cmd_vel', self.engine.offer_twist, msg.twist.linear.x,
                    msg.twist.angular.z, now_ns, stamp_ns)

    def _on_ackermann(self, msg: Any, now_ns: int) -> None:
        """
        Take an AckermannDriveStamped as the bicycle input (v, phi) = (speed, steering_angle).

        Held and limited like any model input (linear.x bounds and acceleration for v,
        max_steering_angle / max_steering_rate for phi), timed out and judged stale by its
        stamp as a TwistStamped; steering_angle_velocity, acceleration and jerk are ignored
        (the node's own rate limits apply), but a NaN or Inf in any field rejects the command.
        """
        drive = msg.drive
        fields = [drive.steering_angle, drive.steering_angle_velocity, drive.speed,
                  drive.acceleration, drive.jerk]
        if not all_finite(fields):
            self._reject('nan', f'ackermann_cmd with a NaN or Inf field: {fields}')
            return
        stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        self._offer('ackermann_cmd', self.engine.offer_input,
                    (drive.speed, drive.steering_angle), now_ns, stamp_ns)

    def _on_wheels(self, msg: Float64MultiArray, now_ns: int) -> None:
        data = list(msg.data)
        if len(data) != 2:
            self._reject('wheels', f'wheel_speeds needs 2 values [left, right] rad/s, got '
                         f'{len(data)}')
            return
        if not all_finite(data):
            self._reject('nan', f'wheel_speeds with a NaN or Inf value: {data}')
            return
        self._offer('wheel_speeds', self.engine.offer_wheel_speeds, data[0], data[1], now_ns)

    def _on_initialpose(self, msg: PoseWithCovarianceStamped) -> None:
        fields = pose_fields(msg.pose.pose)
        try:
            if not (all_finite(fields) and all_finite(msg.pose.covariance)):
                raise ValueError('a NaN or Inf field')
            yaw = quaternion_to_yaw(*fields[3:])
            if abs(fields[0]) > MAX_POSITION or abs(fields[1]) > MAX_POSITION:
                raise ValueError(f'a position beyond {MAX_POSITION:g} m')
        except ValueError as exc:
            self._reject('pose', f'initialpose with {exc}: '
                         f'({", ".join(f"{v:.6g}" for v in fields)})')
            return
        frame = msg.header.frame_id.lstrip('/')
        odom_frame = self.config.robot.odom_frame_id
        if frame and frame != odom_frame:
            self._warn('pose_frame', f'initialpose in frame {frame!r} is applied as a pose in '
                       f'{odom_frame!r} (no TF lookup)')
        with self._lock:
            self.engine.teleport(fields[0], fields[1], yaw)
            self._reset_wall_ns = time.time_ns()
        self._info('teleports', f'teleported to x={fields[0]:.6g} y={fields[1]:.6g} '
                   f'yaw={yaw:.6g} at rest')

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response
                  ) -> Trigger.Response:
        with self._lock:
            x0 = self.engine.reset()
            self._reset_wall_ns = time.time_ns()
            self._wheel_angle = [0.0, 0.0]
        response.success = True
        response.message = f'reset to x={x0[0]:g} y={x0[1]:g} yaw={x0[2]:g} at rest'
        self._info('resets', response.message)
        return response

    # --- the tick ----------------------------------------------------------------------------

    def tick(self, stamp: Time) -> None:
        """
        Step the simulator by exactly dt with the latest command and publish, stamped ``stamp``.

        The command's timeout is evaluated at ``stamp`` (node clock). The state published is
        the state at the end of this step; ``cmd_vel_applied`` carries the input applied over
        it (see doc/NOTES-node.md for the exact convention the offline replay uses).
        """
        stamp_ns = stamp.nanoseconds
        if not self._middleware_call(self._take_commands, stamp_ns):
            return
        with self._lock:
            cfg = self.config
            result = self.engine.tick(stamp_ns)
            if result.fresh:
                self._cmd_latency.append(time.time_ns() - self._cmd_arrival)
            x, u = result.state, result.u_applied
            if cfg.publish_joint_states:
                dt = self.engine.dt
                rate_l, rate_r = wheel_rates(cfg.robot.model, x, u, cfg.joint_params)
                self._wheel_angle[0] += rate_l * dt
                self._wheel_angle[1] += rate_r * dt
                wheel = (list(self._wheel_angle), [rate_l, rate_r])
            else:
                wheel = None
        if result.refusal is not None:  # the last input (or the state) was held instead
            self._warn('step', f'command not applied: {result.refusal}')
        vx, vy, wz = result.twist
        sec, nanosec = divmod(stamp_ns, 1_000_000_000)  # what Time.to_msg() computes
        self._middleware_call(self._publish, sec, nanosec, x[0], x[1], x[2], vx, vy, wz,
                              (u[0], u[1], float(result.epoch)), wheel, cfg.publish_pose)

    def _middleware_call(self, func: Any, *args: Any) -> bool:
        """
        Call a function that takes or publishes; return False if shutdown interrupted it.

        SIGINT / SIGTERM shut the context down from rclpy's signal handler at any moment, so a
        publish can fail mid-tick; that is the end of the run, not an error.
        """
        try:
            func(*args)
        except Exception:  # noqa: B902 - rclpy raises RCLError (private) or InvalidHandle
            if self.context.ok():
                raise
            return False
        return True

    def _publish(self, sec: int, nanosec: int, px: float, py: float, yaw: float, vx: float,
                 vy: float, wz: float, u: tuple[float, float, float], wheel: Any,
                 publish_pose: bool) -> None:
        qx, qy, qz, qw = yaw_to_quaternion(yaw)
        # Same field order as the PatchedMessage field lists in _apply_output_config.
        self._odom_pub.publish(self._odom.with_values(sec, nanosec, px, py, qx, qy, qz, qw,
                                                      vx, vy, wz))
        if publish_pose:
            self._pose_pub.publish(self._pose.with_values(sec, nanosec, px, py, qx, qy, qz, qw))
        self._applied_pub.publish(self._applied.with_values(sec, nanosec, vx, vy, u[2], u[0],
                                                            u[1], wz))
        stamp = self._stamp  # of joint_states and TF
        stamp.sec = sec
        stamp.nanosec = nanosec
        if wheel is not None:
            self._joints.position = wheel[0]
            self._joints.velocity = wheel[1]
            self._joint_pub.publish(self._joints)
        if self._tf is not None:
            tf = self._tf_msg
            tf.transform.translation.x = px
            tf.transform.translation.y = py
            tf.transform.rotation.z = qz
            tf.transform.rotation.w = qw
            self._tf.publish(self._tf_batch)

    # --- diagnostics -------------------------------------------------------------------------

    def _publish_diagnostics(self) -> None:
        now = time.monotonic()
        with self._lock:
            c = self.engine.counts
            steps = c.steps
            values = {
                'commands accepted': c.accepted, 'commands rejected': c.rejected,
                'stale stamped commands': c.stale, 'commands clipped': c.clipped,
                'ticks limited': c.limited_ticks, 'timeouts': c.timeouts, 'steps': steps,
                'skipped ticks': self.skipped_ticks,
            }
            cfg = self.config
            timed_out = self.engine.timed_out
        lateness, self._lateness = self._lateness, []
        latency, self._cmd_latency = self._cmd_latency, []
        series = []
        if len(lateness) > 1:  # wall-clock drivers only
            jitter = sorted(abs(b - a) for a, b in zip(lateness, lateness[1:]))
            series += [('tick lateness', sorted(lateness)), ('tick period jitter', jitter)]
        if latency:  # every driver, simulated time included
            series.append(('command to tick latency', sorted(latency)))
        for label, data in series:
            values[f'{label} p50/p99/max [ms]'] = '/'.join(
                f'{data[min(len(data) - 1, int(q * len(data)))] * 1e-6:.3f}'
                for q in (0.5, 0.99, 1.0))
        t_last, steps_last = self._diag_last
        self._diag_last = (now, steps)
        rate = (steps - steps_last) / (now - t_last) if now > t_last else 0.0
        target = cfg.robot.publish_rate
        status = DiagnosticStatus()
        status.name = f'{self.get_name()}: simulator'
        status.hardware_id = f'{cfg.robot.model} ({cfg.robot.method})'
        status.level = DiagnosticStatus.OK
        status.message = 'running'
        if timed_out:
            status.message = 'running; command timed out, robot stopped'
        values['achieved rate [Hz]'] = f'{rate:.2f}'
        values['target rate [Hz]'] = f'{target:g}'
        values['real-time factor'] = f'{rate * cfg.robot.dt:.3f}'
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        array.status = [status]
        self._middleware_call(self._diag_pub.publish, array)

    def clock_jumped(self, delta_ns: int) -> None:
        """
        Shift remembered command times by a clock jump of ``delta_ns`` (no ticks between).

        Called by the external-clock driver on a backward jump or a seek, so a command keeps
        its age: a fresh one stays fresh, a timed-out one stays timed out.
        """
        with self._lock:
            self.engine.shift_clock(delta_ns)

    def record_lateness(self, late_ns: int) -> None:
        """Record how late [ns] a driver started a tick after its deadline (diagnostics)."""
        self._lateness.append(late_ns)

    def count_skipped(self, ticks: int) -> None:
        """Record ticks a driver skipped (reported on diagnostics)."""
        with self._lock:
            self.skipped_ticks += ticks


class WallRateDriver:
    """
    Tick at 1/dt on the wall clock from a dedicated thread with absolute deadlines.

    Stamps are ``t0 + k * dt`` in the node's clock; the thread sleeps on the monotonic clock
    to the k-th deadline, so a late wake-up does not shift later ticks (no drift).
    """

    MAX_LAG_TICKS = 50  # fall further behind than this and the driver skips ahead

    def __init__(self, node: SimNode) -> None:
        """Prepare (but do not start) the thread."""
        self.node = node
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name='robodyn_tick', daemon=True)

    def start(self) -> None:
        """Start ticking."""
        self._thread.start()

    def stop(self) -> None:
        """Stop ticking and wait for the thread."""
        self._stop.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)

    def _set_priority(self) -> None:
        """Give this thread SCHED_FIFO priority ``tick_thread_priority`` if asked and allowed."""
        node = self.node
        priority = node.config.tick_thread_priority
        if priority <= 0:
            return
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        except (AttributeError, OSError) as exc:
            node.get_logger().warning(
                f'could not give the tick thread real-time priority {priority} ({exc}); it '
                'runs at normal priority (needs CAP_SYS_NICE or an rtprio limit)')
            return
        node.get_logger().info(f'tick thread at real-time priority {priority} (SCHED_FIFO)')

    def _run(self) -> None:
        node = self.node
        self._set_priority()
        context = node.context
        clock = node.get_clock()
        dt_ns = tick_period_ns(node.config.robot.publish_rate)
        spin_ns = min(int(node.config.tick_spin * 1e9), dt_ns // 10)
        t0_ns = clock.now().nanoseconds
        m0_ns = time.monotonic_ns()
        k = 0
        while not self._stop.is_set() and context.ok():
            k += 1
            deadline = m0_ns + k * dt_ns
            remaining = deadline - time.monotonic_ns()
            if remaining > 0:
                if remaining > spin_ns and self._stop.wait((remaining - spin_ns) * 1e-9):
                    break
                while time.monotonic_ns() < deadline:
                    time.sleep(0)  # poll the clock, the GIL free for the executor meanwhile
            elif -remaining > self.MAX_LAG_TICKS * dt_ns:
                behind = -remaining // dt_ns
                node.count_skipped(int(behind))
                k += int(behind)
                deadline = m0_ns + k * dt_ns
            node.record_lateness(time.monotonic_ns() - deadline)
            try:
                node.tick(Time(nanoseconds=t0_ns + k * dt_ns, clock_type=clock.clock_type))
            except Exception as exc:  # noqa: B902 - keep the simulator alive, say why
                if not context.ok() or self._stop.is_set():
                    break  # a publish racing shutdown
                node._warn('tick', f'tick at {t0_ns + k * dt_ns} ns failed: {exc!r}')


class TimerDriver:
    """
    Tick at 1/dt from a steady-clock timer in the node's executor (no second thread).

    Same stamps and deadlines as ``WallRateDriver``: each timer call runs every tick whose
    deadline ``m0 + k dt`` has passed, so a late call catches up instead of dropping ticks.
    """

    MAX_LAG_TICKS = WallRateDriver.MAX_LAG_TICKS

    def __init__(self, node: SimNode) -> None:
        """Prepare (but do not start) the timer."""
        self.node = node
        self._timer = None

    def start(self) -> None:
        """Start ticking."""
        node = self.node
        self._clock = node.get_clock()
        self._dt_ns = tick_period_ns(node.config.robot.publish_rate)
        self._t0_ns = self._clock.now().nanoseconds
        self._m0_ns = time.monotonic_ns()
        self._k = 0
        self._timer = node.create_timer(self._dt_ns * 1e-9, self._on_timer,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _on_timer(self) -> None:
        node = self.node
        now = time.monotonic_ns()
        due = (now - self._m0_ns) // self._dt_ns
        if due - self._k > self.MAX_LAG_TICKS:
            node.count_skipped(int(due - self._k - 1))
            self._k = due - 1
        while self._k < due:
            self._k += 1
            node.record_lateness(now - (self._m0_ns + self._k * self._dt_ns))
            node.tick(Time(nanoseconds=self._t0_ns + self._k * self._dt_ns,
                           clock_type=self._clock.clock_type))

    def stop(self) -> None:
        """Stop ticking."""
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None


def make_driver(node: SimNode) -> Driver:
    """
    Return the driver that decides when ``node`` ticks.

    Simulated time (``publish_clock`` / ``step_mode``: the node owns /clock; ``use_sim_time``:
    it follows an external /clock) is driven by ``robodyn_ros.node.timing``; otherwise the
    wall clock drives ``WallRateDriver`` (``TimerDriver`` with ROBODYN_TICK_DRIVER=timer).
    """
    driver = make_sim_time_driver(node)
    if driver is None:
        driver = TimerDriver(node) if os.environ.get('ROBODYN_TICK_DRIVER') == 'timer' \
            else WallRateDriver(node)
    return driver


def main(args: list[str] | None = None) -> int:
    """
    Run sim_node until SIGINT, SIGTERM or SIGHUP (exit 0); exit 2 on an invalid parameter.

    A stop signal at any moment (``cmdline.stop_on_signals``) ends the run the same way: what
    exists is torn down in order, by this thread, with no signal handler touching rclpy.
    """
    stop = stop_on_signals()
    reason = init_rclpy(args)
    if reason is not None:
        print(f'[{NODE_NAME}] invalid arguments: {reason}', file=sys.stderr, flush=True)
        return 2
    if stop.is_set():  # a signal during the imports or rclpy's start
        rclpy.try_shutdown()
        return 0
    try:
        node = SimNode()
    except ParamError as exc:
        print(f'[{NODE_NAME}] invalid parameter: {exc}', file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        return 2
    # The tick thread needs the GIL promptly even while callbacks run (default is 5 ms).
    sys.setswitchinterval(2e-4)
    driver = make_driver(node)
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    wake = node.create_guard_condition(lambda: None)  # ends the executor's wait on a stop
    try:
        with stop.waking(wake.trigger):
            if not stop.is_set():
                driver.start()
            while not stop.is_set():
                executor.spin_once()
    finally:
        driver.stop()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
