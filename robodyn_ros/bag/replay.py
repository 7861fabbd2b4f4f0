"""
Offline replay of a bag's command topic through the core, tick for tick as sim_node does.

No DDS and no wall clock: the tick times are the stamps of the recorded ``odom`` (the node's
tick times), so a replay differs from the node only where a command's arrival falls on the
other side of a tick. The loop only feeds the recorded commands, in receive order, to the
node's own per-robot engine (``core.engine.TickEngine``: hold, timeout, stale stamps, limits,
mapping, step) and ticks it on the recorded tick times. No rule or equation lives here.

Command topics:

- ``cmd_vel`` (Twist or TwistStamped): each message takes effect at the first tick at or after
  its receive timestamp, and is judged at that tick's stamp t_k as the node does: a stamped
  command older than the timeout at t_k is dropped, else accepted at min(stamp, t_k); an
  unstamped one is accepted at t_k (its timeout runs from there); non-finite ones are
  rejected; the engine limits (``RobotSpec.twist_limits``) and maps the twist at every tick.
- ``cmd_vel_applied`` (TwistStamped stamped with the tick time): ``angular.x, angular.y``
  carry the model input the node applied at that tick (doc/NOTES-node.md); replaying it
  reproduces the recorded odometry to rounding.
- ``wheel_speeds`` (Float64MultiArray ``[left, right]`` rad/s, diff_drive only), mapped on
  arrival.
- ``ackermann_cmd`` (ackermann_msgs/AckermannDriveStamped, bicycle with ``command_type:
  ackermann``): the input (v, phi) = (drive.speed, drive.steering_angle), judged by its stamp
  like a TwistStamped; a NaN or Inf in any field is rejected, as the node does.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
import math
from typing import Any

import numpy as np

from robodyn_ros.bag.cdr import odometry_fields, twist_fields, twist_stamped_fields
from robodyn_ros.bag.errors import BagError, BagFormatError, TopicNotFoundError, TopicTypeError
from robodyn_ros.bag.reader import BagReader
from robodyn_ros.core import (
    CoreError, get_model, RobotSpec, stamp_is_stale, tick_period_ns, TickEngine,
    wheel_speeds_to_input)
from robodyn_ros.core.frames import quaternion_to_yaw

TWIST = 'geometry_msgs/msg/Twist'
TWIST_STAMPED = 'geometry_msgs/msg/TwistStamped'
WHEELS = 'std_msgs/msg/Float64MultiArray'
ACKERMANN = 'ackermann_msgs/msg/AckermannDriveStamped'
ODOMETRY = 'nav_msgs/msg/Odometry'
POSE_STAMPED = 'geometry_msgs/msg/PoseStamped'
POSE_COV_STAMPED = 'geometry_msgs/msg/PoseWithCovarianceStamped'

COMMAND_TOPICS = ('cmd_vel_applied', 'cmd_vel', 'wheel_speeds', 'ackermann_cmd')
"""Command topics in the order ``regress`` picks the first one present."""

AT_TICK = np.iinfo(np.int64).max
"""``Recording.accept_ns`` of an unstamped command: accepted at the tick that takes it."""

APPLIED_TOLERANCE = 1e-9
"""Position [m] and heading [rad] tolerance of a ``cmd_vel_applied`` replay."""


class ReplayError(BagError):
    """The replay cannot run (bad parameters for the core, no ticks, wrong model)."""


@dataclass
class Recording:
    """
    The series a replay needs, decoded from a bag.

    Times are integer nanoseconds (bag receive times for raw commands, header stamps for
    ``cmd_vel_applied`` and odometry).
    """

    command_topic: str
    command_kind: str  # 'twist', 'applied', 'wheels' or 'ackermann'
    command_ns: np.ndarray  # (K,) int64 receive times: the order commands reach the hold
    command: np.ndarray  # (K, 2): (linear.x, angular.z), or the model input
    accept_ns: np.ndarray  # (K,) int64 stamps (AT_TICK: none, accepted at the tick's stamp)
    odom_topic: str
    odom_ns: np.ndarray  # (N,) int64 header stamps = tick times
    odom_pose: np.ndarray  # (N, 3): x [m], y [m], yaw [rad]
    odom_twist: np.ndarray  # (N, 2): linear.x [m/s], angular.z [rad/s] (body frame)
    rejected: int = 0  # commands dropped as stale, non-finite or of the wrong length
    epoch: np.ndarray | None = None  # (K,) cmd_vel_applied reset epochs (twist.linear.z)
    initialpose_ns: np.ndarray | None = None  # receive times of initialpose teleports
    initialpose: np.ndarray | None = None  # (P, 3) x, y, yaw of each teleport
    applied_ns: np.ndarray | None = None  # cmd_vel_applied stamps, when the bag has them
    applied: np.ndarray | None = None  # (K', 2) cmd_vel_applied twists


@dataclass
class ReplayResult:
    """Replayed trajectory on the recorded tick times, beside what was recorded."""

    spec: RobotSpec
    recording: Recording
    start: str  # 'bag' or 'config'
    dt: float  # [s]
    t_ns: np.ndarray  # (N,) tick times compared
    recorded_pose: np.ndarray  # (N, 3)
    recorded_twist: np.ndarray  # (N, 2)
    state: np.ndarray  # (N, n) replayed state after each tick
    u_applied: np.ndarray  # (N, m)
    twist: np.ndarray  # (N, 2) replayed body (v_x, omega_z)
    timeouts: int = 0
    resets: int = 0  # ~/reset re-anchorings seen in the cmd_vel_applied epoch
    noise_skip: int = 0  # node ticks before the first recorded one (noise stream alignment)

    def events_line(self) -> str:
        """Return one line counting the replay's timeouts, resets and aligned noise draws."""
        return (f'replay events: {self.timeouts} command timeout(s), {self.resets} reset(s) '
                f'followed, {self.noise_skip} noise draw(s) skipped to align with the recording')

    @property
    def t(self) -> np.ndarray:
        """Tick times [s] relative to the first compared tick."""
        return (self.t_ns - self.t_ns[0]) * 1e-9 if len(self.t_ns) else np.zeros(0)

    @property
    def pose(self) -> np.ndarray:
        """Replayed (x, y, yaw), shape (N, 3)."""
        hi = get_model(self.spec.model).heading_index
        yaw = self.state[:, hi] if hi is not None else np.zeros(len(self.state))
        return np.column_stack([self.state[:, 0], self.state[:, 1], yaw])


def pick_command_topic(reader: BagReader) -> str:
    """
    Return the first of ``COMMAND_TOPICS`` the bag holds with messages.

    :raises TopicNotFoundError: none is present (the message lists the topics present).
    """
    for name in COMMAND_TOPICS:
        for candidate in (name, '/' + name):
            info = reader.topics.get(candidate)
            if info is not None and info.message_count > 0:
                return info.name
    present = ', '.join(f'{t.name} ({t.msgtype}, {t.message_count})'
                        for t in reader.topics.values()) or 'none'
    raise TopicNotFoundError(f'{reader.path}: no messages on any command topic '
                             f'({", ".join(COMMAND_TOPICS)}); topics present: {present}')


def _command_kind(topic: str, msgtype: str) -> str:
    if msgtype == WHEELS:
        return 'wheels'
    if msgtype == ACKERMANN:
        return 'ackermann'
    if topic.rstrip('/').endswith('cmd_vel_applied'):
        if msgtype != TWIST_STAMPED:
            raise TopicTypeError(f'{topic} holds {msgtype}, expected {TWIST_STAMPED}')
        return 'applied'
    return 'twist'


def load_recording(reader: BagReader, *, command_topic: str | None = None,
                   odom_topic: str = 'odom', timeout: float = 0.5,
                   wheel_params: Mapping[str, float] | None = None,
                   model: str = 'diff_drive', require_odom: bool = True) -> Recording:
    """
    Decode the command and odometry series of an open bag.

    :param reader: An open bag.
    :param command_topic: The command topic; None picks the first of ``COMMAND_TOPICS``.
    :param odom_topic: The recorded odometry (its stamps are the tick times).
    :param timeout: The node's ``cmd_vel_timeout`` [s] (stale stamped commands are dropped).
    :param wheel_params: Model parameters, to map wheel speeds on arrival as the node does.
    :param model: The model name, for that mapping.
    :param require_odom: False: a bag without the odometry topic is accepted (the replay then
        ticks at ``publish_rate`` from the first command and there is nothing to compare).
    :raises TopicNotFoundError: a topic is absent.
    :raises TopicTypeError: a topic has the wrong type.
    :raises BagFormatError: the bag holds no odometry or undecodable messages.
    """
    cmd_name = command_topic or pick_command_topic(reader)
    cmd_info = reader.topic(cmd_name, (TWIST, TWIST_STAMPED, WHEELS, ACKERMANN))
    try:
        odom_info: Any = reader.topic(odom_topic, (ODOMETRY,))
    except TopicNotFoundError:
        if require_odom:
            raise
        odom_info = None
    applied_info = None
    for candidate in ('/cmd_vel_applied', 'cmd_vel_applied'):
        info = reader.topics.get(candidate)
        if info is not None and info.msgtype == TWIST_STAMPED and info.name != cmd_info.name:
            applied_info = info
    kind = _command_kind(cmd_info.name, cmd_info.msgtype)
    teleport_info = None
    for candidate in ('/initialpose', 'initialpose'):
        info = reader.topics.get(candidate)
        if info is not None and info.msgtype == POSE_COV_STAMPED:
            teleport_info = info
    teleport_ns: list[int] = []
    teleports: list[tuple[float, float, float]] = []

    cmd_ns: list[int] = []
    accept_ns: list[int] = []
    epochs: list[float] = []
    cmd: list[tuple[float, float]] = []
    odom_ns: list[int] = []
    odom: list[tuple[float, float, float, float, float]] = []
    applied_ns: list[int] = []
    applied: list[tuple[float, float]] = []
    rejected = 0
    topics = [cmd_info.name] + ([odom_info.name] if odom_info else []) \
        + ([applied_info.name] if applied_info else []) \
        + ([teleport_info.name] if teleport_info else [])
    decode = reader.decode
    for topic, t_receive, data in reader.messages(topics):
        if odom_info is not None and topic == odom_info.name:
            stamp, pose, twist = _odometry(reader, data)
            odom_ns.append(stamp)
            odom.append((pose[0], pose[1], quaternion_to_yaw(*pose[3:7]), twist[0], twist[5]))
            continue
        if teleport_info is not None and topic == teleport_info.name:
            msg = decode(POSE_COV_STAMPED, data)
            q = msg.pose.pose.orientation
            values = (msg.pose.pose.position.x, msg.pose.pose.position.y, q.x, q.y, q.z, q.w)
            if all(math.isfinite(v) for v in values):  # the node rejects NaN / Inf poses
                try:
                    yaw = quaternion_to_yaw(*values[2:])
                except ValueError:  # a zero quaternion: the node rejects it too
                    continue
                teleport_ns.append(t_receive)
                teleports.append((values[0], values[1], yaw))
            continue
        if applied_info is not None and topic == applied_info.name:
            stamp, fields = _twist_stamped(reader, data)
            applied_ns.append(stamp)
            applied.append((fields[3], fields[4]))
            continue
        if kind == 'wheels':
            values = list(decode(WHEELS, data).data)
            if len(values) != 2 or not all(math.isfinite(v) for v in values):
                rejected += 1  # the node rejects a wrong length or a NaN / Inf speed
                continue
            try:
                u = wheel_speeds_to_input(model, values[0], values[1], wheel_params or {})
            except (CoreError, KeyError) as err:
                raise ReplayError(f'{cmd_info.name}: {err}') from None
            cmd_ns.append(t_receive)
            accept_ns.append(AT_TICK)
            cmd.append((float(u[0]), float(u[1])))
            continue
        if kind == 'ackermann':
            msg = decode(ACKERMANN, data)
            drive = msg.drive
            values = [drive.steering_angle, drive.steering_angle_velocity, drive.speed,
                      drive.acceleration, drive.jerk]
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            if not all(math.isfinite(v) for v in values) \
                    or stamp_is_stale(stamp, t_receive, timeout):
                rejected += 1  # as the node: a NaN / Inf field, or stale on arrival
                continue
            cmd_ns.append(t_receive)
            accept_ns.append(stamp if stamp != 0 else AT_TICK)
            cmd.append((float(drive.speed), float(drive.steering_angle)))
            continue
        if cmd_info.msgtype == TWIST_STAMPED:
            stamp, fields = _twist_stamped(reader, data)
        else:
            stamp, fields = 0, _twist(reader, data)
        if kind == 'applied':
            cmd_ns.append(stamp)
            accept_ns.append(stamp)
            cmd.append((fields[3], fields[4]))
            epochs.append(fields[2])
            continue
        if not all(math.isfinite(v) for v in fields):
            rejected += 1
            continue
        if stamp_is_stale(stamp, t_receive, timeout):
            rejected += 1  # stale on arrival, so stale at the tick too: the node drops it
            continue
        cmd_ns.append(t_receive)
        accept_ns.append(stamp if stamp != 0 else AT_TICK)  # a zero stamp counts as now
        cmd.append((fields[0], fields[5]))

    if not odom_ns and odom_info is not None:
        raise BagFormatError(f'{reader.path}: no messages on {odom_info.name}, nothing to '
                             'compare or tick on')
    order = np.argsort(np.array(odom_ns, dtype=np.int64), kind='stable')
    odom_arr = np.array(odom, dtype=float).reshape(-1, 5)[order]
    cmd_order = np.argsort(np.array(cmd_ns, dtype=np.int64), kind='stable')
    rec = Recording(
        command_topic=cmd_info.name,
        command_kind=kind,
        command_ns=np.array(cmd_ns, dtype=np.int64)[cmd_order],
        command=np.array(cmd, dtype=float).reshape(-1, 2)[cmd_order],
        accept_ns=np.array(accept_ns, dtype=np.int64)[cmd_order],
        odom_topic=odom_info.name if odom_info is not None else '',
        odom_ns=np.array(odom_ns, dtype=np.int64)[order],
        odom_pose=odom_arr[:, :3],
        odom_twist=odom_arr[:, 3:],
        rejected=rejected,
        epoch=np.array(epochs)[cmd_order] if kind == 'applied' else None,
    )
    if teleport_ns:
        rec.initialpose_ns = np.array(teleport_ns, dtype=np.int64)
        rec.initialpose = np.array(teleports, dtype=float).reshape(-1, 3)
    if applied_ns:
        a_order = np.argsort(np.array(applied_ns, dtype=np.int64), kind='stable')
        rec.applied_ns = np.array(applied_ns, dtype=np.int64)[a_order]
        rec.applied = np.array(applied, dtype=float).reshape(-1, 2)[a_order]
    return rec


def _odometry(reader: BagReader, data: bytes) -> tuple[int, tuple[float, ...],
                                                       tuple[float, ...]]:
    fields = odometry_fields(data)
    if fields is not None:
        return fields
    msg = reader.decode(ODOMETRY, data)
    p, q, lin, ang = (msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist.linear,
                      msg.twist.twist.angular)
    return (msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec,
            (p.x, p.y, p.z, q.x, q.y, q.z, q.w), (lin.x, lin.y, lin.z, ang.x, ang.y, ang.z))


def _twist_stamped(reader: BagReader, data: bytes) -> tuple[int, tuple[float, ...]]:
    fields = twist_stamped_fields(data)
    if fields is not None:
        return fields
    msg = reader.decode(TWIST_STAMPED, data)
    return (msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec,
            _twist_tuple(msg.twist))


def _twist(reader: BagReader, data: bytes) -> tuple[float, ...]:
    fields = twist_fields(data)
    return fields if fields is not None else _twist_tuple(reader.decode(TWIST, data))


def _twist_tuple(twist: Any) -> tuple[float, ...]:
    return (float(twist.linear.x), float(twist.linear.y), float(twist.linear.z),
            float(twist.angular.x), float(twist.angular.y), float(twist.angular.z))


PROGRESS_STEP = 5000
"""Ticks between two calls of replay's progress callback."""


def replay(rec: Recording, spec: RobotSpec, *, start: str = 'auto',
           progress: Callable[[int, int], None] | None = None,
           max_skip: int = 200_000) -> ReplayResult:
    """
    Step the core through the recorded ticks under the recorded commands.

    :param rec: The decoded recording.
    :param spec: Model, limits, noise, timeout and rate from the node's parameters.
    :param start: ``'bag'``: start from the first recorded odometry (pose, and speed for
        unicycle_dynamic) and compare from the second tick on; ``'config'``: start from the
        configured initial pose with a fresh noise generator, the first recorded odometry
        being the node's first tick; ``'auto'``: ``'bag'``. With process noise, ``'bag'``
        first finds how many ticks the node had made before the first recorded one (by
        matching that tick's ``cmd_vel_applied`` step against the seeded noise stream, up to
        ``max_skip`` ticks), so a recording started mid-run still replays exactly.
    :param progress: Called as ``progress(done, total)`` every ``PROGRESS_STEP`` ticks and
        once with ``done == total`` at the end.
    :raises ReplayError: the spec does not build a Simulator or a command does not map.
    """
    if start == 'auto':
        start = 'bag'
    if start not in ('bag', 'config'):
        raise ReplayError(f'unknown start {start!r}; expected auto, bag or config')
    try:
        model = get_model(spec.model)
    except (CoreError, ValueError) as err:
        raise ReplayError(f'parameter model: {err}') from None
    if rec.command_kind == 'wheels' and model.name != 'diff_drive':
        raise ReplayError(f'{rec.command_topic} holds wheel speeds, which drive only model '
                          f'diff_drive, not {model.name}')
    if rec.command_kind == 'ackermann' and model.name != 'bicycle':
        raise ReplayError(f'{rec.command_topic} holds Ackermann commands, which drive only '
                          f'model bicycle, not {model.name}')
    if not spec.publish_rate > 0.0:
        raise ReplayError(f'publish_rate must be > 0 Hz, got {spec.publish_rate}')
    dt = 1.0 / float(spec.publish_rate)

    synthetic = len(rec.odom_ns) == 0
    if synthetic:  # no recorded odometry: tick at the node's rate from the first command
        if len(rec.command_ns) == 0:
            raise ReplayError(f'{rec.command_topic} holds no usable command and the bag no '
                              'odometry: nothing to replay')
        start = 'config'
    if start == 'bag':
        if len(rec.odom_ns) < 2:
            raise ReplayError(f'{rec.odom_topic} holds {len(rec.odom_ns)} message(s); a replay '
                              'from the bag needs at least two')
        x0 = _state_from_odom(model, rec.odom_pose[0], rec.odom_twist[0])
        first = 1
    else:
        x0 = list(spec.x0) if spec.x0 is not None else None
        first = 0
    try:
        engine = TickEngine(spec, x0=x0)
    except (CoreError, ValueError, TypeError) as err:
        raise ReplayError(f'parameters do not build the simulator: {err}') from None
    noise_skip = 0
    if start == 'bag':
        u0 = _applied_before(rec)
        if spec.noisy:
            noise_skip = _align_noise(rec, spec, x0, u0, dt, max_skip)
            engine.skip_noise_draws(noise_skip)  # one draw per step the node made before
        if u0 is not None:
            engine.set_u_applied(u0)

    if synthetic:
        dt_ns = tick_period_ns(spec.publish_rate)
        tail = spec.cmd_vel_timeout if spec.cmd_vel_timeout > 0.0 else 1.0  # [s] after last
        count = int((rec.command_ns[-1] - rec.command_ns[0]) // dt_ns) \
            + int(math.ceil(tail / dt)) + 1
        ticks = rec.command_ns[0] + dt_ns * np.arange(1, count + 1, dtype=np.int64)
    else:
        ticks = rec.odom_ns[first:]
    n_ticks = len(ticks)
    states = np.empty((n_ticks, model.n_states))
    inputs = np.empty((n_ticks, model.n_inputs))
    twist = np.empty((n_ticks, 2))
    # Raw twists are limited and mapped by the engine at each tick; applied inputs and wheel
    # speeds (mapped on arrival by load_recording) are model inputs, held as they are.
    offer = engine.offer_twist if rec.command_kind == 'twist' else _input_offer(engine)
    cmd_ns = rec.command_ns.tolist()
    stamps = [0 if stamp == AT_TICK else stamp for stamp in rec.accept_ns.tolist()]
    cmd = rec.command.tolist()
    epochs = rec.epoch.tolist() if rec.epoch is not None else [0.0] * len(cmd_ns)
    epoch = epochs[0] if epochs else 0.0
    n_cmd = len(cmd_ns)
    j = 0
    if start == 'bag':  # commands up to the first recorded tick are already in the hold
        t_first = int(rec.odom_ns[0])
        while j < n_cmd and cmd_ns[j] <= t_first:
            offer(*cmd[j], t_first, stamps[j])
            epoch = epochs[j]
            j += 1
    resets = 0
    timeouts = 0
    tick = engine.tick
    k = 0
    try:
        for k, t_ns in enumerate(ticks.tolist()):
            while j < n_cmd and cmd_ns[j] <= t_ns:
                if epochs[j] != epoch:  # the node was reset just before this tick's step
                    epoch = epochs[j]
                    pose = _reset_pose(rec, t_ns, dt)
                    if pose is None:
                        engine.reset()
                    else:
                        engine.teleport(*pose)
                    resets += 1
                offer(*cmd[j], t_ns, stamps[j])  # refused when stale at this tick, as the node
                j += 1
            result = tick(t_ns)
            if result.timed_out:
                timeouts += 1
            # What the node publishes on odom: the truth unless the odometry errors are on.
            states[k] = result.odom
            inputs[k] = result.u_applied
            twist[k] = result.odom_twist[0], result.odom_twist[2]
            if progress is not None and (k + 1) % PROGRESS_STEP == 0 and k + 1 < n_ticks:
                progress(k + 1, n_ticks)  # the last tick's call follows the loop, once
    except CoreError as err:
        raise ReplayError(f'tick at t={ticks[k] * 1e-9:.9f} s: {err}') from None
    if progress is not None:
        progress(n_ticks, n_ticks)

    return ReplayResult(
        spec=spec, recording=rec, start=start, dt=dt, t_ns=np.asarray(ticks),
        recorded_pose=rec.odom_pose[first:], recorded_twist=rec.odom_twist[first:],
        state=states, u_applied=inputs, twist=twist, timeouts=timeouts, resets=resets,
        noise_skip=noise_skip)


def _state_from_odom(model: Any, pose: np.ndarray, twist: np.ndarray) -> list[float]:
    names = model.state_names
    if names[:3] == ('x', 'y', 'theta'):
        state = [float(pose[0]), float(pose[1]), float(pose[2])]
        if len(names) == 4 and names[3] == 'v':
            state.append(float(twist[0]))
        return state
    raise ReplayError(f'model {model.name} has no pose state to start from a bag; use '
                      '--start config')


def _applied_before(rec: Recording) -> np.ndarray | None:
    """Return the input the node applied at the first recorded tick, when the bag has it."""
    if rec.command_kind == 'applied':
        stamps, values = rec.command_ns, rec.command
    elif rec.applied_ns is not None and rec.applied is not None:
        stamps, values = rec.applied_ns, rec.applied
    else:
        return None
    index = int(np.searchsorted(stamps, rec.odom_ns[0]))
    if index >= len(stamps) or stamps[index] != rec.odom_ns[0]:
        return None
    return np.array(values[index], dtype=float)


def _align_noise(rec: Recording, spec: RobotSpec, x0: list[float], u0: np.ndarray | None,
                 dt: float, max_skip: int) -> int:
    """Return the number of noise draws the node made before the second recorded tick's."""
    if rec.command_kind == 'applied':
        stamps, values = rec.command_ns, rec.command
    elif rec.applied_ns is not None and rec.applied is not None:
        stamps, values = rec.applied_ns, rec.applied
    else:
        raise ReplayError('a recording with process noise replays from the bag only when it '
                          'holds cmd_vel_applied; otherwise use --start config')
    index = int(np.searchsorted(stamps, rec.odom_ns[1]))
    if index >= len(stamps) or stamps[index] != rec.odom_ns[1]:
        raise ReplayError('no cmd_vel_applied at the second recorded tick to align the noise '
                          'stream; use --start config')
    u1 = np.array(values[index], dtype=float)
    target = rec.odom_pose[1]
    sim = spec.simulator(x0)
    hi = sim.model.heading_index
    for skip in range(max_skip + 1):
        sim.reset(x0)
        if u0 is not None:
            sim.set_u_applied(u0)
        state = sim.step(u1, dt).state  # draws once: the next candidate starts one later
        dyaw = math.remainder(float(state[hi]) - float(target[2]), 2.0 * math.pi) \
            if hi is not None else 0.0
        if math.hypot(state[0] - target[0], state[1] - target[1]) <= APPLIED_TOLERANCE \
                and abs(dyaw) <= APPLIED_TOLERANCE:
            return skip
    raise ReplayError(f'the first recorded step matches none of the first {max_skip} draws of '
                      f'noise_seed {spec.noise_seed}; wrong seed or noise std?')


def _reset_pose(rec: Recording, t_ns: int, dt: float) -> list[float] | None:
    """
    Return the pose (x, y, yaw) the node was teleported to just before the tick at ``t_ns``.

    An ``initialpose`` received within two ticks before it (receive times jitter against the
    tick) is a teleport to that pose at rest; None: it was ``~/reset`` (the initial pose).
    """
    if rec.initialpose_ns is not None and rec.initialpose is not None:
        window = int(2 * dt * 1e9)
        index = int(np.searchsorted(rec.initialpose_ns, t_ns + window // 4, side='right')) - 1
        if index >= 0 and rec.initialpose_ns[index] > t_ns - window:
            return rec.initialpose[index].tolist()
    return None


def _input_offer(engine: TickEngine) -> Callable[[float, float, int, int], Any]:
    """Return ``offer(u0, u1, now_ns, stamp_ns)`` handing a recorded model input to the engine."""
    def offer(u0: float, u1: float, now_ns: int, stamp_ns: int) -> Any:
        return engine.offer_input((u0, u1), now_ns, stamp_ns)
    return offer
