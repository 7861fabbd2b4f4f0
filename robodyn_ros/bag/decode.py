"""
Decoding the messages a replay reads into plain series (a step of ``load_recording``).

``decode`` reads the topics ``bag.topics.choose_sources`` chose, in the bag's order, and keeps
times as the bag holds them (receive times in the recorder's clock; ``bag.clocks`` aligns them
afterwards). It drops what the node would drop whatever the clock: non-finite values, wheel
speeds of the wrong length, zero quaternions. Each message type has one reader here; the fast
CDR readers of ``bag.cdr`` serve the per-tick types, rosbags' decoder the rest (and any
message they cannot read).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
import math
from typing import Any

from robodyn_ros.bag.cdr import (
    applied_input_fields, odometry_fields, twist_fields, twist_stamped_fields)
from robodyn_ros.bag.errors import BagFormatError, ReplayError
from robodyn_ros.bag.reader import BagReader
from robodyn_ros.bag.topics import (
    ACKERMANN, FLOAT64_ARRAY, is_applied_input, ODOMETRY, POSE_COV_STAMPED, Sources, TWIST,
    TWIST_STAMPED, WHEELS)
from robodyn_ros.core import CoreError, wheel_speeds_to_input
from robodyn_ros.core.applied import parse_applied_input
from robodyn_ros.core.frames import quaternion_to_yaw


@dataclass
class LegacyLayout:
    """
    What a ``cmd_vel_applied`` read in the old layout held: whether the input is in it.

    The old node wrote (v_x, v_y, epoch, u_0, u_1, omega_z) into (linear.x, linear.y,
    linear.z, angular.x, angular.y, angular.z); the node since ``cmd_input_applied`` writes the
    body twist only, the other three fields zero. A topic whose rows move the robot (a nonzero
    body twist) but never carry an input or an epoch is in the new layout: its input is zero
    only because it is not there.
    """

    rows: int = 0
    with_input: int = 0  # rows with a nonzero u or epoch (angular.x, angular.y, linear.z)
    with_twist: int = 0  # rows with a nonzero body twist (linear.x, linear.y, angular.z)

    def count(self, fields: tuple[float, ...]) -> None:
        """Count one row's six twist fields."""
        self.rows += 1
        if fields[2] or fields[3] or fields[4]:
            self.with_input += 1
        if fields[0] or fields[1] or fields[5]:
            self.with_twist += 1

    @property
    def twist_only(self) -> bool:
        """Whether the rows are the new node's body twists, with no applied input in them."""
        return self.with_twist > 0 and self.with_input == 0


@dataclass
class Decoded:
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
    legacy: dict[str, LegacyLayout] = field(default_factory=dict)  # per cmd_vel_applied read

    def add_odometry(self, reader: BagReader, t_receive: int, data: bytes) -> None:
        """Append one odometry message: stamp, receive time, (x, y, yaw, v_x, omega_z)."""
        stamp, pose, twist = odometry(reader, data)
        self.odom_ns.append(stamp)
        self.odom_receive.append(t_receive)
        self.odom.append((pose[0], pose[1], quaternion_to_yaw(*pose[3:7]), twist[0], twist[5]))

    def read_applied(self, reader: BagReader, topic: str,
                     data: bytes) -> tuple[int, float, list[float]]:
        """
        Return (tick stamp [ns], reset epoch, applied input u) of one applied-input message.

        ``cmd_input_applied`` rows (``core.applied``); in a bag from before that topic,
        ``cmd_vel_applied`` (stamp in the header, epoch in linear.z, u in angular.x /
        angular.y), whose content is counted in ``legacy`` (``LegacyLayout``).
        """
        if is_applied_input(topic):
            return applied_input(reader, topic, data)
        stamp, fields = twist_stamped(reader, data)
        layout = self.legacy.get(topic)
        if layout is None:
            layout = self.legacy[topic] = LegacyLayout()
        layout.count(fields)
        return stamp, fields[2], [fields[3], fields[4]]


def decode(reader: BagReader, src: Sources, model: str,
           wheel_params: Mapping[str, float] | None) -> Decoded:
    """
    Decode every message of the chosen topics; drop what is invalid whatever the clock.

    :param model: the model name, to map wheel speeds on arrival as the node does.
    :param wheel_params: the model parameters of that mapping.
    :raises ReplayError: a wheel speed does not map to the model's input.
    :raises BagFormatError: an applied-input row with a bad layout.
    """
    out = Decoded()
    command = _command_reader(reader, src, model, wheel_params)
    odom_name = src.odom.name if src.odom is not None else None
    teleport_name = src.teleport.name if src.teleport is not None else None
    applied_name = src.applied.name if src.applied is not None else None
    for topic, t_receive, data in reader.messages(src.names()):
        if topic == odom_name:
            out.add_odometry(reader, t_receive, data)
        elif topic == teleport_name:
            _add_teleport(reader, out, t_receive, data)
        elif topic == applied_name:
            stamp, _, u = out.read_applied(reader, topic, data)
            out.applied_ns.append(stamp)
            out.applied.append((u[0], u[1]))
        else:
            command(out, t_receive, data)
    return out


def _add_teleport(reader: BagReader, out: Decoded, t_receive: int, data: bytes) -> None:
    msg = reader.decode(POSE_COV_STAMPED, data)
    q = msg.pose.pose.orientation
    values = (msg.pose.pose.position.x, msg.pose.pose.position.y, q.x, q.y, q.z, q.w)
    if all(math.isfinite(v) for v in values):  # the node rejects NaN / Inf poses
        try:
            yaw = quaternion_to_yaw(*values[2:])
        except ValueError:  # a zero quaternion: the node rejects it too
            return
        out.teleport_ns.append(t_receive)
        out.teleports.append((values[0], values[1], yaw))


def _command_reader(reader: BagReader, src: Sources, model: str,
                    wheel_params: Mapping[str, float] | None) -> Any:
    """Return ``add(out, t_receive, data)`` appending one command of the source's kind."""
    name = src.command.name

    def add_applied(out: Decoded, t_receive: int, data: bytes) -> None:
        stamp, epoch, u = out.read_applied(reader, name, data)  # taken at its tick stamp
        out.cmd_receive.append(stamp)
        out.cmd_stamp.append(stamp)
        out.cmd.append((u[0], u[1]))
        out.epochs.append(epoch)

    def add_wheels(out: Decoded, t_receive: int, data: bytes) -> None:
        values = list(reader.decode(WHEELS, data).data)
        if len(values) != 2 or not all(math.isfinite(v) for v in values):
            out.rejected += 1  # the node rejects a wrong length or a NaN / Inf speed
            return
        try:
            u = wheel_speeds_to_input(model, values[0], values[1], wheel_params or {})
        except (CoreError, KeyError) as err:
            raise ReplayError(f'{name}: {err}') from None
        out.cmd_receive.append(t_receive)
        out.cmd_stamp.append(0)
        out.cmd.append((float(u[0]), float(u[1])))

    def add_ackermann(out: Decoded, t_receive: int, data: bytes) -> None:
        msg = reader.decode(ACKERMANN, data)
        drive = msg.drive
        values = [drive.steering_angle, drive.steering_angle_velocity, drive.speed,
                  drive.acceleration, drive.jerk]
        if not all(math.isfinite(v) for v in values):
            out.rejected += 1  # as the node: a NaN / Inf in any field
            return
        out.cmd_receive.append(t_receive)  # stale ones go with the others (drop_stale)
        out.cmd_stamp.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
        out.cmd.append((float(drive.speed), float(drive.steering_angle)))

    stamped = src.command.msgtype == TWIST_STAMPED

    def add_twist(out: Decoded, t_receive: int, data: bytes) -> None:
        stamp, fields = twist_stamped(reader, data) if stamped else (0, twist(reader, data))
        if not all(math.isfinite(v) for v in fields):
            out.rejected += 1
            return
        out.cmd_receive.append(t_receive)
        out.cmd_stamp.append(stamp)
        out.cmd.append((fields[0], fields[5]))

    return {'applied': add_applied, 'wheels': add_wheels, 'ackermann': add_ackermann,
            'twist': add_twist}[src.kind]


def odometry(reader: BagReader, data: bytes) -> tuple[int, tuple[float, ...],
                                                      tuple[float, ...]]:
    """Return (stamp [ns], pose (x, y, z, qx, qy, qz, qw), twist (6 values)) of an Odometry."""
    fields = odometry_fields(data)
    if fields is not None:
        return fields
    msg = reader.decode(ODOMETRY, data)
    p, q, lin, ang = (msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist.linear,
                      msg.twist.twist.angular)
    return (msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec,
            (p.x, p.y, p.z, q.x, q.y, q.z, q.w), (lin.x, lin.y, lin.z, ang.x, ang.y, ang.z))


def twist_stamped(reader: BagReader, data: bytes) -> tuple[int, tuple[float, ...]]:
    """Return (stamp [ns], (lx, ly, lz, ax, ay, az)) of a TwistStamped."""
    fields = twist_stamped_fields(data)
    if fields is not None:
        return fields
    msg = reader.decode(TWIST_STAMPED, data)
    return (msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec,
            _twist_tuple(msg.twist))


def applied_input(reader: BagReader, topic: str, data: bytes) -> tuple[int, float, list[float]]:
    """
    Return (tick stamp [ns], reset epoch, applied input u) of one ``cmd_input_applied`` row.

    :raises BagFormatError: a row whose label does not name its entries (``core.applied``).
    """
    row = applied_input_fields(data)
    if row is None:
        msg = reader.decode(FLOAT64_ARRAY, data)
        row = (msg.layout.dim[0].label if len(msg.layout.dim) else '', list(msg.data))
    try:
        return parse_applied_input(*row)
    except CoreError as err:
        raise BagFormatError(f'{topic}: {err}') from None


def twist(reader: BagReader, data: bytes) -> tuple[float, ...]:
    """Return (lx, ly, lz, ax, ay, az) of a Twist."""
    fields = twist_fields(data)
    return fields if fields is not None else _twist_tuple(reader.decode(TWIST, data))


def _twist_tuple(msg: Any) -> tuple[float, ...]:
    return (float(msg.linear.x), float(msg.linear.y), float(msg.linear.z),
            float(msg.angular.x), float(msg.angular.y), float(msg.angular.z))
