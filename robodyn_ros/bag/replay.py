"""
Offline replay of a bag's command topic through the core, tick for tick as sim_node does.

No DDS and no wall clock: the tick times are the stamps of the recorded ``odom`` (the node's
tick times), so a replay differs from the node only where a command's arrival falls on the
other side of a tick. The loop only feeds the recorded commands, in receive order, to the
node's own per-robot engine (``core.engine.TickEngine``: hold, timeout, stale stamps, limits,
mapping, step) and ticks it on the recorded tick times. No rule or equation lives here.

Each compared tick steps the model by the recorded stamp difference, in sub-steps no longer
than the nominal period across a gap (``bag.spacing``); command receive times in another clock
than the odometry's stamps are detected and aligned, or refused (``bag.clocks``).

Command topics:

- ``cmd_vel`` (Twist or TwistStamped), or the bag's only Twist topic: each message takes
  effect at the first tick at or after its receive timestamp, and is judged at that tick's
  stamp t_k as the node does: a stamped command older than the timeout at t_k is dropped,
  else accepted at min(stamp, t_k); an unstamped one is accepted at t_k (its timeout runs
  from there); non-finite ones are rejected; the engine limits (``RobotSpec.twist_limits``)
  and maps the twist at every tick.
- ``cmd_input_applied`` (Float64MultiArray, one row per tick, layout ``core.applied``): the
  tick's stamp, the reset epoch and the model input the node applied at that tick; replaying
  it reproduces the recorded odometry to rounding. Bags from before that topic carry the
  same input in ``cmd_vel_applied`` (TwistStamped stamped with the tick time: u in
  ``angular.x, angular.y``, the epoch in ``linear.z``), replayed the same way; in a bag that
  has ``cmd_input_applied``, ``cmd_vel_applied`` is the applied body twist only, so asking for
  it replays ``cmd_input_applied`` (a note says so).
- ``wheel_speeds`` (Float64MultiArray ``[left, right]`` rad/s, diff_drive only), mapped on
  arrival.
- ``ackermann_cmd`` (ackermann_msgs/AckermannDriveStamped, bicycle with ``command_type:
  ackermann``): the input (v, phi) = (drive.speed, drive.steering_angle), judged by its stamp
  like a TwistStamped; a NaN or Inf in any field is rejected, as the node does.
- No command at all (``odometry_only``): the odometry's own body twist drives the model
  between its stamps, the consistency check of any recording with odometry.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
import math
from typing import Any

import numpy as np

from robodyn_ros.bag import clocks
from robodyn_ros.bag.cdr import odometry_fields, twist_fields, twist_stamped_fields
from robodyn_ros.bag.errors import BagError, BagFormatError, TopicNotFoundError, TopicTypeError
from robodyn_ros.bag.reader import BagReader, TopicInfo
from robodyn_ros.bag.spacing import Spacing, substep_dt, substeps
from robodyn_ros.core import (
    CoreError, get_model, RobotSpec, stamp_is_stale, tick_period_ns, TickEngine,
    wheel_speeds_to_input)
from robodyn_ros.core.applied import APPLIED_INPUT_TOPIC, parse_applied_input
from robodyn_ros.core.frames import quaternion_to_yaw

TWIST = 'geometry_msgs/msg/Twist'
TWIST_STAMPED = 'geometry_msgs/msg/TwistStamped'
FLOAT64_ARRAY = 'std_msgs/msg/Float64MultiArray'
WHEELS = FLOAT64_ARRAY
ACKERMANN = 'ackermann_msgs/msg/AckermannDriveStamped'
ODOMETRY = 'nav_msgs/msg/Odometry'
POSE_STAMPED = 'geometry_msgs/msg/PoseStamped'
POSE_COV_STAMPED = 'geometry_msgs/msg/PoseWithCovarianceStamped'

COMMAND_TOPICS = (APPLIED_INPUT_TOPIC, 'cmd_vel_applied', 'cmd_vel', 'wheel_speeds',
                  'ackermann_cmd')
"""Command topics in the order ``regress`` picks the first one present."""

AT_TICK = np.iinfo(np.int64).max
"""``Recording.accept_ns`` of an unstamped command: accepted at the tick that takes it."""

APPLIED_TOLERANCE = 1e-9
"""Position [m] and heading [rad] tolerance of a replay of the applied input."""


class ReplayError(BagError):
    """The replay cannot run (bad parameters for the core, no ticks, wrong model)."""


@dataclass
class Recording:
    """
    The series a replay needs, decoded from a bag.

    Times are integer nanoseconds in the odometry's clock: header stamps for ``cmd_vel_applied``
    and odometry, receive times (aligned when the recorder's clock is another) for raw commands.
    """

    command_topic: str
    command_kind: str  # 'twist', 'applied', 'wheels', 'ackermann' or 'odometry' (its own twist)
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
    clock: clocks.ClockCheck = field(default_factory=lambda: clocks.ClockCheck(False, 0.0, 0.0))
    notes: list[str] = field(default_factory=list)  # how topics were chosen, for the user


@dataclass
class ReplayResult:
    """Replayed trajectory on the recorded tick times, beside what was recorded."""

    spec: RobotSpec
    recording: Recording
    start: str  # 'bag' or 'config'
    dt: float  # [s] nominal tick period
    t_ns: np.ndarray  # (N,) tick times compared
    recorded_pose: np.ndarray  # (N, 3)
    recorded_twist: np.ndarray  # (N, 2)
    state: np.ndarray  # (N, n) replayed state after each tick
    u_applied: np.ndarray  # (N, m)
    twist: np.ndarray  # (N, 2) replayed body (v_x, omega_z)
    timeouts: int = 0  # times the held command timed out (events, as the node counts them)
    resets: int = 0  # ~/reset re-anchorings seen in the cmd_vel_applied epoch
    noise_skip: int = 0  # node ticks before the first recorded one (noise stream alignment)
    change: np.ndarray | None = None  # (N, 2) sum of step * |dv|, step * |dw| into each tick
    spacing: Spacing | None = None
    applied_commands: int = 0  # commands the engine accepted (stale ones at their tick not)
    timed_out_ticks: int = 0

    def events_line(self) -> str:
        """Return one line counting the replay's timeouts, resets and aligned noise draws."""
        return (f'replay events: {self.timeouts} command timeout(s), {self.resets} reset(s) '
                f'followed, {self.noise_skip} noise draw(s) skipped to align with the '
                f'recording; {self.timed_out_ticks} step(s) ran timed out')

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


def _find(reader: BagReader, name: str) -> TopicInfo | None:
    for candidate in (name, '/' + name):
        info = reader.topics.get(candidate)
        if info is not None and info.message_count > 0:
            return info
    return None


def pick_command_topic(reader: BagReader) -> str:
    """
    Return the first of ``COMMAND_TOPICS`` the bag holds, else its only Twist topic.

    A teleop recording (``/turtle1/cmd_vel``, a namespaced robot) has no ``cmd_vel``: when the
    bag holds exactly one Twist / TwistStamped topic with messages (``cmd_vel_applied`` aside),
    that is the command topic; ``command_note`` says so.

    :raises TopicNotFoundError: none is present, or several Twist topics (the message names
        them and ``--command``).
    """
    for name in COMMAND_TOPICS:
        info = _find(reader, name)
        if info is not None:
            return info.name
    twists = sorted(t.name for t in reader.topics.values()
                    if t.msgtype in (TWIST, TWIST_STAMPED) and t.message_count > 0
                    and not t.name.rstrip('/').endswith('cmd_vel_applied'))
    if len(twists) == 1:
        return twists[0]
    if twists:
        raise TopicNotFoundError(
            f'{reader.path}: no {", ".join(COMMAND_TOPICS)}, and several Twist topics: '
            f'{", ".join(twists)}; choose one with --command TOPIC')
    present = ', '.join(f'{t.name} ({t.msgtype}, {t.message_count})'
                        for t in reader.topics.values()) or 'none'
    raise TopicNotFoundError(f'{reader.path}: no messages on any command topic '
                             f'({", ".join(COMMAND_TOPICS)}) nor any Twist topic; topics '
                             f'present: {present} (--odometry-only checks an odometry alone)')


def command_note(topic: str) -> str | None:
    """Return the note printed when the command topic is not one of ``COMMAND_TOPICS``."""
    if topic.strip('/') in COMMAND_TOPICS:
        return None
    return (f'no {", ".join(COMMAND_TOPICS)} in the bag: replaying its only Twist topic '
            f'{topic} (--command TOPIC to choose another)')


def _is_applied_input(topic: str) -> bool:
    return topic.rstrip('/').endswith(APPLIED_INPUT_TOPIC)


def _command_kind(topic: str, msgtype: str) -> str:
    if _is_applied_input(topic):
        if msgtype != FLOAT64_ARRAY:
            raise TopicTypeError(f'{topic} holds {msgtype}, expected {FLOAT64_ARRAY}')
        return 'applied'
    if msgtype == WHEELS:
        return 'wheels'
    if msgtype == ACKERMANN:
        return 'ackermann'
    if topic.rstrip('/').endswith('cmd_vel_applied'):
        if msgtype != TWIST_STAMPED:
            raise TopicTypeError(f'{topic} holds {msgtype}, expected {TWIST_STAMPED}')
        return 'applied'
    return 'twist'


@dataclass
class _Sources:
    """The topics a recording is decoded from."""

    command: TopicInfo
    kind: str
    odom: TopicInfo | None
    applied: TopicInfo | None  # the applied input beside raw commands (start, noise)
    teleport: TopicInfo | None
    note: str | None = None  # a topic replaced by another, for the user

    def names(self) -> list[str]:
        """Return the topic names to read."""
        return [info.name for info in (self.command, self.odom, self.applied, self.teleport)
                if info is not None]


@dataclass
class _Raw:
    """Decoded series, times as the bag holds them (receive times in the recorder's clock)."""

    cmd_receive: list[int] = field(default_factory=list)
    cmd_stamp: list[int] = field(default_factory=list)  # 0: unstamped
    cmd: list[tuple[float, float]] = field(default_factory=list)
    epochs: list[float] = field(default_factory=list)
    odom_ns: list[int] = field(default_factory=list)
    odom_receive: list[int] = field(default_factory=list)
    odom: list[tuple[float, float, float, float, float]] = field(default_factory=list)
    applied_ns: list[int] = field(default_factory=list)
    applied: list[tuple[float, float]] = field(default_factory=list)
    teleport_ns: list[int] = field(default_factory=list)
    teleports: list[tuple[float, float, float]] = field(default_factory=list)
    rejected: int = 0


def _sources(reader: BagReader, command_topic: str | None, odom_topic: str,
             require_odom: bool) -> _Sources:
    cmd_info = reader.topic(command_topic or pick_command_topic(reader),
                            (TWIST, TWIST_STAMPED, WHEELS, ACKERMANN))
    inputs = _find(reader, APPLIED_INPUT_TOPIC)
    if inputs is not None and inputs.msgtype != FLOAT64_ARRAY:
        inputs = None
    note = None
    if inputs is not None and cmd_info.name.rstrip('/').endswith('cmd_vel_applied'):
        note = (f'{cmd_info.name} holds the applied body twist only in this bag: replaying '
                f'the applied input from {inputs.name}')
        cmd_info = inputs
    try:
        odom_info: TopicInfo | None = reader.topic(odom_topic, (ODOMETRY,))
    except TopicNotFoundError:
        if require_odom:
            raise
        odom_info = None
    applied_info = inputs if inputs is not None and inputs.name != cmd_info.name else None
    for candidate in ('/cmd_vel_applied', 'cmd_vel_applied'):  # before cmd_input_applied
        info = reader.topics.get(candidate)
        if inputs is None and info is not None and info.msgtype == TWIST_STAMPED \
                and info.name != cmd_info.name:
            applied_info = info
    teleport_info = None
    for candidate in ('/initialpose', 'initialpose'):
        info = reader.topics.get(candidate)
        if info is not None and info.msgtype == POSE_COV_STAMPED:
            teleport_info = info
    return _Sources(cmd_info, _command_kind(cmd_info.name, cmd_info.msgtype), odom_info,
                    applied_info, teleport_info, note)


def _decode(reader: BagReader, src: _Sources, model: str,
            wheel_params: Mapping[str, float] | None) -> _Raw:
    """Decode every message; drop what is invalid whatever the clock (non-finite, length)."""
    raw = _Raw()
    decode = reader.decode
    stamped = src.command.msgtype == TWIST_STAMPED
    for topic, t_receive, data in reader.messages(src.names()):
        if src.odom is not None and topic == src.odom.name:
            stamp, pose, twist = _odometry(reader, data)
            raw.odom_ns.append(stamp)
            raw.odom_receive.append(t_receive)
            raw.odom.append((pose[0], pose[1], quaternion_to_yaw(*pose[3:7]), twist[0],
                             twist[5]))
        elif src.teleport is not None and topic == src.teleport.name:
            msg = decode(POSE_COV_STAMPED, data)
            q = msg.pose.pose.orientation
            values = (msg.pose.pose.position.x, msg.pose.pose.position.y, q.x, q.y, q.z, q.w)
            if all(math.isfinite(v) for v in values):  # the node rejects NaN / Inf poses
                try:
                    yaw = quaternion_to_yaw(*values[2:])
                except ValueError:  # a zero quaternion: the node rejects it too
                    continue
                raw.teleport_ns.append(t_receive)
                raw.teleports.append((values[0], values[1], yaw))
        elif src.applied is not None and topic == src.applied.name:
            stamp, _, u = _applied(reader, src.applied.name, data)
            raw.applied_ns.append(stamp)
            raw.applied.append((u[0], u[1]))
        elif src.kind == 'applied':  # taken at its tick stamp, in the odometry's clock
            stamp, epoch, u = _applied(reader, src.command.name, data)
            raw.cmd_receive.append(stamp)
            raw.cmd_stamp.append(stamp)
            raw.cmd.append((u[0], u[1]))
            raw.epochs.append(epoch)
        elif src.kind == 'wheels':
            values = list(decode(WHEELS, data).data)
            if len(values) != 2 or not all(math.isfinite(v) for v in values):
                raw.rejected += 1  # the node rejects a wrong length or a NaN / Inf speed
                continue
            try:
                u = wheel_speeds_to_input(model, values[0], values[1], wheel_params or {})
            except (CoreError, KeyError) as err:
                raise ReplayError(f'{src.command.name}: {err}') from None
            raw.cmd_receive.append(t_receive)
            raw.cmd_stamp.append(0)
            raw.cmd.append((float(u[0]), float(u[1])))
        elif src.kind == 'ackermann':
            msg = decode(ACKERMANN, data)
            drive = msg.drive
            values = [drive.steering_angle, drive.steering_angle_velocity, drive.speed,
                      drive.acceleration, drive.jerk]
            if not all(math.isfinite(v) for v in values):
                raw.rejected += 1  # as the node: a NaN / Inf in any field
                continue
            raw.cmd_receive.append(t_receive)  # stale ones go with the others (_drop_stale)
            raw.cmd_stamp.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
            raw.cmd.append((float(drive.speed), float(drive.steering_angle)))
        else:
            stamp, fields = _twist_stamped(reader, data) if stamped \
                else (0, _twist(reader, data))
            if not all(math.isfinite(v) for v in fields):
                raw.rejected += 1
            else:
                raw.cmd_receive.append(t_receive)
                raw.cmd_stamp.append(stamp)
                raw.cmd.append((fields[0], fields[5]))
    return raw


def _align_clocks(raw: _Raw, src: _Sources) -> clocks.ClockCheck:
    """
    Put receive times into the odometry's clock when the recorder's is another (bag.clocks).

    :raises ReplayError: the clocks differ and the bag does not relate them.
    """
    check = clocks.check(np.array(raw.odom_receive, dtype=np.int64),
                         np.array(raw.odom_ns, dtype=np.int64))
    if not check.aligned:
        return check
    align = clocks.Alignment(np.array(raw.odom_receive, dtype=np.int64),
                             np.array(raw.odom_ns, dtype=np.int64))
    mapped = False
    try:
        if src.kind != 'applied' and raw.cmd_receive:
            receive = np.array(raw.cmd_receive, dtype=np.int64)
            aligned = align.to_odometry_clock(receive, src.command.name)
            stamps = np.array(raw.cmd_stamp, dtype=np.int64)
            has = stamps != 0
            if has.any():  # stamps in the recorder's clock are mapped too
                near_raw = np.median(np.abs(stamps[has] - receive[has]))
                near_aligned = np.median(np.abs(stamps[has] - aligned[has]))
                if near_raw < near_aligned:
                    stamps[has] = align.to_odometry_clock(stamps[has], src.command.name)
                    raw.cmd_stamp = stamps.tolist()
                    mapped = True
            raw.cmd_receive = aligned.tolist()
        if raw.teleport_ns:
            raw.teleport_ns = align.to_odometry_clock(
                np.array(raw.teleport_ns, dtype=np.int64), 'initialpose').tolist()
    except clocks.ClockMismatch as err:
        raise ReplayError(f'clocks differ: {err}') from None
    return replace(check, stamps_mapped=mapped)


def _drop_stale(raw: _Raw, timeout: float) -> None:
    """Drop stamped commands stale on arrival (so stale at their tick too: the node drops them)."""
    keep = [i for i, (t, s) in enumerate(zip(raw.cmd_receive, raw.cmd_stamp))
            if not stamp_is_stale(s, t, timeout)]
    raw.rejected += len(raw.cmd_receive) - len(keep)
    raw.cmd_receive = [raw.cmd_receive[i] for i in keep]
    raw.cmd_stamp = [raw.cmd_stamp[i] for i in keep]
    raw.cmd = [raw.cmd[i] for i in keep]


def _assemble(raw: _Raw, src: _Sources, clock: clocks.ClockCheck) -> Recording:
    order = np.argsort(np.array(raw.odom_ns, dtype=np.int64), kind='stable')
    odom_arr = np.array(raw.odom, dtype=float).reshape(-1, 5)[order]
    cmd_order = np.argsort(np.array(raw.cmd_receive, dtype=np.int64), kind='stable')
    accept = [s if s != 0 else AT_TICK for s in raw.cmd_stamp]  # a zero stamp counts as now
    rec = Recording(
        command_topic=src.command.name,
        command_kind=src.kind,
        command_ns=np.array(raw.cmd_receive, dtype=np.int64)[cmd_order],
        command=np.array(raw.cmd, dtype=float).reshape(-1, 2)[cmd_order],
        accept_ns=np.array(accept, dtype=np.int64)[cmd_order],
        odom_topic=src.odom.name if src.odom is not None else '',
        odom_ns=np.array(raw.odom_ns, dtype=np.int64)[order],
        odom_pose=odom_arr[:, :3],
        odom_twist=odom_arr[:, 3:],
        rejected=raw.rejected,
        epoch=np.array(raw.epochs)[cmd_order] if src.kind == 'applied' else None,
        clock=clock,
    )
    for note in (src.note, command_note(src.command.name)):
        if note:
            rec.notes.append(note)
    if raw.teleport_ns:
        rec.initialpose_ns = np.array(raw.teleport_ns, dtype=np.int64)
        rec.initialpose = np.array(raw.teleports, dtype=float).reshape(-1, 3)
    if raw.applied_ns:
        a_order = np.argsort(np.array(raw.applied_ns, dtype=np.int64), kind='stable')
        rec.applied_ns = np.array(raw.applied_ns, dtype=np.int64)[a_order]
        rec.applied = np.array(raw.applied, dtype=float).reshape(-1, 2)[a_order]
    return rec


def load_recording(reader: BagReader, *, command_topic: str | None = None,
                   odom_topic: str = 'odom', timeout: float = 0.5,
                   wheel_params: Mapping[str, float] | None = None,
                   model: str = 'diff_drive', require_odom: bool = True) -> Recording:
    """
    Decode the command and odometry series of an open bag.

    Named steps: choose the topics, decode, align the clocks, drop stale commands, assemble.

    :param reader: An open bag.
    :param command_topic: The command topic; None: ``pick_command_topic``.
    :param odom_topic: The recorded odometry (its stamps are the tick times).
    :param timeout: The node's ``cmd_vel_timeout`` [s] (stale stamped commands are dropped).
    :param wheel_params: Model parameters, to map wheel speeds on arrival as the node does.
    :param model: The model name, for that mapping.
    :param require_odom: False: a bag without the odometry topic is accepted (the replay then
        ticks at ``publish_rate`` from the first command and there is nothing to compare).
    :raises TopicNotFoundError: a topic is absent.
    :raises TopicTypeError: a topic has the wrong type.
    :raises BagFormatError: the bag holds no odometry or undecodable messages.
    :raises ReplayError: the clocks differ in a way the bag does not relate.
    """
    src = _sources(reader, command_topic, odom_topic, require_odom)
    raw = _decode(reader, src, model, wheel_params)
    if not raw.odom_ns and src.odom is not None:
        raise BagFormatError(f'{reader.path}: no messages on {src.odom.name}, nothing to '
                             'compare or tick on')
    clock = _align_clocks(raw, src)
    _drop_stale(raw, timeout)
    return _assemble(raw, src, clock)


def load_odometry(reader: BagReader, *, odom_topic: str = 'odom') -> Recording:
    """
    Decode an odometry stream as a recording that its own body twist drives (odometry only).

    Each interval between two odometry stamps is driven by the mean of the body twists
    (linear.x, angular.z) at its two ends, received just after the interval's first stamp.

    :raises TopicNotFoundError: no such topic; :raises BagFormatError: fewer than 2 messages.
    """
    info = reader.topic(odom_topic, (ODOMETRY,))
    raw = _Raw()
    for _, t_receive, data in reader.messages([info.name]):
        stamp, pose, twist = _odometry(reader, data)
        raw.odom_ns.append(stamp)
        raw.odom.append((pose[0], pose[1], quaternion_to_yaw(*pose[3:7]), twist[0], twist[5]))
    if len(raw.odom_ns) < 2:
        raise BagFormatError(f'{reader.path}: {info.name} holds {len(raw.odom_ns)} message(s); '
                             'an odometry-only check needs at least two')
    order = np.argsort(np.array(raw.odom_ns, dtype=np.int64), kind='stable')
    stamps = np.array(raw.odom_ns, dtype=np.int64)[order]
    odom = np.array(raw.odom, dtype=float)[order]
    mean = 0.5 * (odom[:-1, 3:] + odom[1:, 3:])
    return Recording(
        command_topic=info.name, command_kind='odometry', command_ns=stamps[:-1] + 1,
        command=mean, accept_ns=np.full(len(mean), AT_TICK, dtype=np.int64),
        odom_topic=info.name, odom_ns=stamps, odom_pose=odom[:, :3], odom_twist=odom[:, 3:])


def odometry_spec(spec: RobotSpec) -> RobotSpec:
    """Return the spec an odometry-only check runs: the model, no limits, noise or timeout."""
    return replace(spec, limits=None, twist_limits=None, noise_std=None, cmd_vel_timeout=0.0)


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


def _applied(reader: BagReader, topic: str, data: bytes) -> tuple[int, float, list[float]]:
    """
    Return (tick stamp [ns], reset epoch, applied input u) of one applied-input message.

    ``cmd_input_applied`` rows (``core.applied``); in a bag from before that topic,
    ``cmd_vel_applied`` (stamp in the header, epoch in linear.z, u in angular.x / angular.y).
    """
    if not _is_applied_input(topic):
        stamp, fields = _twist_stamped(reader, data)
        return stamp, fields[2], [fields[3], fields[4]]
    msg = reader.decode(FLOAT64_ARRAY, data)
    label = msg.layout.dim[0].label if len(msg.layout.dim) else ''
    try:
        return parse_applied_input(label, list(msg.data))
    except CoreError as err:
        raise BagFormatError(f'{topic}: {err}') from None


def _twist(reader: BagReader, data: bytes) -> tuple[float, ...]:
    fields = twist_fields(data)
    return fields if fields is not None else _twist_tuple(reader.decode(TWIST, data))


def _twist_tuple(twist: Any) -> tuple[float, ...]:
    return (float(twist.linear.x), float(twist.linear.y), float(twist.linear.z),
            float(twist.angular.x), float(twist.angular.y), float(twist.angular.z))


PROGRESS_STEP = 5000
"""Ticks between two calls of replay's progress callback."""

_NEVER = np.iinfo(np.int64).max


class _Feed:
    """Hands the recorded commands to the engine in receive order, following resets."""

    def __init__(self, rec: Recording, engine: TickEngine, dt: float) -> None:
        self.rec = rec
        self.engine = engine
        self.dt = dt
        # Raw twists are limited and mapped by the engine at each tick; applied inputs and wheel
        # speeds (mapped on arrival by load_recording) are model inputs, held as they are.
        if rec.command_kind in ('twist', 'odometry'):
            self.offer = engine.offer_twist
        elif rec.command_kind == 'ackermann':
            self.offer = engine.offer_ackermann
        else:
            self.offer = _input_offer(engine)
        self.cmd_ns = rec.command_ns.tolist()
        self.stamps = [0 if stamp == AT_TICK else stamp for stamp in rec.accept_ns.tolist()]
        self.cmd = rec.command.tolist()
        self.epochs = rec.epoch.tolist() if rec.epoch is not None else [0.0] * len(self.cmd_ns)
        self.epoch = self.epochs[0] if self.epochs else 0.0
        self.j = 0
        self.resets = 0
        self.next_ns = self.cmd_ns[0] if self.cmd_ns else _NEVER  # receive time of the next

    def _advance(self, j: int) -> None:
        self.j = j
        self.next_ns = self.cmd_ns[j] if j < len(self.cmd_ns) else _NEVER

    def before_start(self, t_first: int) -> None:
        """Offer the commands received up to the first recorded tick (already in the hold)."""
        cmd_ns, j = self.cmd_ns, self.j
        while j < len(cmd_ns) and cmd_ns[j] <= t_first:
            self.offer(*self.cmd[j], t_first, self.stamps[j])
            self.epoch = self.epochs[j]
            j += 1
        self._advance(j)

    def until(self, t_ns: int) -> None:
        """Offer every command received up to ``t_ns``, as the node's tick at ``t_ns`` takes."""
        cmd_ns, j, n = self.cmd_ns, self.j, len(self.cmd_ns)
        while j < n and cmd_ns[j] <= t_ns:
            if self.epochs[j] != self.epoch:  # the node was reset just before this tick's step
                self.epoch = self.epochs[j]
                pose = _reset_pose(self.rec, t_ns, self.dt)
                if pose is None:
                    self.engine.reset()
                else:
                    self.engine.teleport(*pose)
                self.resets += 1
            self.offer(*self.cmd[j], t_ns, self.stamps[j])  # refused when stale at this tick
            j += 1
        self._advance(j)


def _check(rec: Recording, spec: RobotSpec, start: str) -> tuple[str, Any]:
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
    if len(rec.odom_ns) == 0:  # no recorded odometry: tick at the node's rate from a command
        if len(rec.command_ns) == 0:
            raise ReplayError(f'{rec.command_topic} holds no usable command and the bag no '
                              'odometry: nothing to replay')
        start = 'config'
    if start == 'bag' and len(rec.odom_ns) < 2:
        raise ReplayError(f'{rec.odom_topic} holds {len(rec.odom_ns)} message(s); a replay '
                          'from the bag needs at least two')
    return start, model


def _engine_at_start(rec: Recording, spec: RobotSpec, model: Any, start: str,
                     max_skip: int) -> tuple[TickEngine, int]:
    """Return the engine at the replay's start state (noise aligned) and its noise skip."""
    if start == 'bag':
        x0 = _state_from_odom(model, rec.odom_pose[0], rec.odom_twist[0])
    else:
        x0 = list(spec.x0) if spec.x0 is not None else None
    try:
        engine = TickEngine(spec, x0=x0)
    except (CoreError, ValueError, TypeError) as err:
        raise ReplayError(f'parameters do not build the simulator: {err}') from None
    noise_skip = 0
    if start == 'bag':
        u0 = _applied_before(rec)
        if spec.noisy:
            noise_skip = _align_noise(rec, spec, x0, u0, spec.dt, max_skip)
            engine.skip_noise_draws(noise_skip)  # one draw per step the node made before
        if u0 is not None:
            engine.set_u_applied(u0)
    return engine, noise_skip


def _tick_times(rec: Recording, spec: RobotSpec, start: str) -> tuple[np.ndarray, int]:
    """Return the compared tick times and the time the first interval starts from."""
    period_ns = tick_period_ns(spec.publish_rate)
    if len(rec.odom_ns) == 0:  # from the first command until the timeout after the last
        tail = spec.cmd_vel_timeout if spec.cmd_vel_timeout > 0.0 else 1.0  # [s]
        count = int((rec.command_ns[-1] - rec.command_ns[0]) // period_ns) \
            + int(math.ceil(tail / spec.dt)) + 1
        first = int(rec.command_ns[0])
        return first + period_ns * np.arange(1, count + 1, dtype=np.int64), first
    if start == 'bag':
        return rec.odom_ns[1:], int(rec.odom_ns[0])
    return rec.odom_ns, int(rec.odom_ns[0]) - period_ns  # the node's first tick: one period


def replay(rec: Recording, spec: RobotSpec, *, start: str = 'auto',
           progress: Callable[[int, int], None] | None = None,
           max_skip: int = 200_000, grid: Any = None) -> ReplayResult:
    """
    Step the core through the recorded ticks under the recorded commands.

    Named steps: check, the engine at the start state, the tick times, the loop (commands fed
    up to each step's time, sub-steps by ``bag.spacing``), the result.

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
    :param grid: the map (a ``core.world.OccupancyGrid``) the node ran in: with the spec's
        ``footprint_radius`` its collisions are replayed (None: no map).
    :raises ReplayError: the spec does not build a Simulator, a command does not map, or the
        bag's commands exist but none was applied.
    """
    start, model = _check(rec, spec, start)
    engine, noise_skip = _engine_at_start(rec, spec, model, start, max_skip)
    engine.set_grid(grid)
    ticks, previous = _tick_times(rec, spec, start)
    feed = _Feed(rec, engine, spec.dt)
    if start == 'bag':  # commands up to the first recorded tick are already in the hold
        feed.before_start(int(rec.odom_ns[0]))
    period_ns = tick_period_ns(spec.publish_rate)
    nominal = spec.dt
    n_ticks = len(ticks)
    states = np.empty((n_ticks, model.n_states))
    inputs = np.empty((n_ticks, model.n_inputs))
    twist = np.empty((n_ticks, 2))
    change = np.zeros((n_ticks, 2))
    intervals = np.zeros(n_ticks, dtype=np.int64)
    last_v, last_w = (rec.odom_twist[0] if start == 'bag' else (0.0, 0.0))
    last_v, last_w = float(last_v), float(last_w)
    state, u_applied = engine.odom_state, engine.u_applied
    timed_out_ticks = 0
    steps = 0
    tick = engine.tick
    until = feed.until
    t_sub = previous
    try:
        for k, t_ns in enumerate(ticks.tolist()):
            interval = t_ns - previous
            n = substeps(interval, period_ns)
            dt = substep_dt(interval, n, period_ns, nominal) if n else 0.0
            cv = cw = 0.0
            for i in range(1, n + 1):
                t_sub = t_ns if i == n else previous + interval * i // n
                if feed.next_ns <= t_sub:
                    until(t_sub)
                result = tick(t_sub, dt)
                # What the node publishes on odom: the truth unless the odometry errors are on.
                v, w = result.odom_twist[0], result.odom_twist[2]
                cv += dt * abs(v - last_v)
                cw += dt * abs(w - last_w)
                last_v, last_w = v, w
                state, u_applied = result.odom, result.u_applied
                if result.timed_out:
                    timed_out_ticks += 1
            steps += n
            if n == 0:
                until(t_ns)  # a repeated stamp: no step, the commands up to it are taken
            states[k] = state
            inputs[k] = u_applied
            twist[k] = last_v, last_w
            change[k] = cv, cw
            intervals[k] = interval
            previous = t_ns
            if progress is not None and (k + 1) % PROGRESS_STEP == 0 and k + 1 < n_ticks:
                progress(k + 1, n_ticks)  # the last tick's call follows the loop, once
    except CoreError as err:
        raise ReplayError(f'tick at t={t_sub * 1e-9:.9f} s: {err}') from None
    if progress is not None:
        progress(n_ticks, n_ticks)
    applied = engine.counts.accepted
    if applied == 0 and len(rec.command_ns) and rec.command_kind != 'odometry':
        raise ReplayError(
            f'none of the {len(rec.command_ns)} commands on {rec.command_topic} was applied '
            f'(received {rec.command_ns[0] * 1e-9:.9g}..{rec.command_ns[-1] * 1e-9:.9g} s, '
            f'ticks at {ticks[0] * 1e-9:.9g}..{ticks[-1] * 1e-9:.9g} s); nothing was replayed')
    first = 1 if start == 'bag' else 0
    return ReplayResult(
        spec=spec, recording=rec, start=start, dt=nominal, t_ns=np.asarray(ticks),
        recorded_pose=rec.odom_pose[first:], recorded_twist=rec.odom_twist[first:],
        state=states, u_applied=inputs, twist=twist, timeouts=engine.counts.timeouts,
        resets=feed.resets, noise_skip=noise_skip, change=change,
        spacing=Spacing.of(intervals, period_ns, steps), applied_commands=applied,
        timed_out_ticks=timed_out_ticks)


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
