"""
What one robot publishes per tick: odom, pose, joint_states, the applied command and TF.

``RobotOutputs`` owns the publishers and the reused messages of one robot. ``configure(cfg)``
writes a configuration's constant fields (frame ids, covariances, joint names) into message
templates: Odometry, PoseStamped, joint_states and cmd_vel_applied are serialised once per
configuration (``patched.PatchedMessage``), so a tick only writes its stamp, pose and twist
(the wheels' angles and rates) into those bytes; cmd_input_applied likewise, and the robot's
own TFMessage from ``tf_template``, the template a fleet's TFMessage is built from. Where a
template is refused (not little-endian plain CDR, an offset not unique) the rclpy message is
published instead, with the same content. New templates each time, swapped in whole, so a
tick in progress publishes the old configuration or the new one, never a mix.
``joint_state(result)`` integrates the wheel angles (call it under the node's lock, as
``reset_wheels``); ``publish(stamp_ns, result, wheel)`` sends everything stamped ``stamp_ns``
(outside the lock: it never blocks on the executor).

``FleetOutputs`` publishes a fleet's robots together (node/fleet.py): each message kind's
templates of every robot in one ``patched.PatchedBatch`` (every robot's stamp, pose and twist
written by one numpy assignment per field type, then the bytes cut per robot and published on
the robot's publisher), and the one TFMessage of every robot's transform serialised once and
patched the same way (``patched.ScatteredFields``). Same bytes as each robot's own
``publish``, but handed to the middleware only while the topic has a subscription (they are
volatile: nobody would receive the others); a configuration whose messages are not patchable
publishes robot by robot.

Message layouts (doc/node.md): odom's twist is the body twist in the body frame (REP-105);
cmd_vel_applied (TwistStamped, body frame) is the applied body twist only (``linear.x``,
``linear.y``, ``angular.z``; the other fields zero); cmd_input_applied (Float64MultiArray) is
the raw model input u and the reset epoch, laid out by ``core.applied`` (labelled, stamped).
"""

from __future__ import annotations

from typing import Any

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, TwistStamped
from nav_msgs.msg import Odometry
import numpy as np
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from robodyn_ros.cdr_patch import PatchTemplate
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from .params import SimConfig
from .patched import PatchedBatch, PatchedMessage, ScatteredFields
from ..core.applied import (applied_input_label, applied_input_row, APPLIED_INPUT_TOPIC,
                            HEADER_NAMES)
from ..core.commands import wheel_rates
from ..core.engine import TickResult
from ..core.frames import yaw_to_quaternion

__all__ = ['QOS', 'NO_PUBLISHER_EVENTS', 'NO_SUBSCRIPTION_EVENTS', 'event_kwargs',
           'STAMP_FIELDS', 'pose_fields', 'ODOM_FIELDS', 'POSE_FIELDS',
           'APPLIED_FIELDS', 'TF_FIELDS', 'tf_template', 'RobotOutputs', 'FleetOutputs']

#: QoS of every per-tick output and of the command inputs: reliable, keep-last 10.
QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)

#: tf2_ros's TransformBroadcaster QoS (DynamicBroadcasterQoS): reliable, keep-last 100, volatile.
TF_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)

#: A fleet's per-robot publishers and subscriptions register no QoS event handlers. rclpy's
#: default ones (incompatible QoS, incompatible type: a warning on this side; the other side
#: logs its own) are two waitables per entity, and the executor walks every waitable in Python
#: on each wake-up, with a list membership test per waitable: 14 per robot, so at 1000 robots
#: one wake-up took over a second of the GIL, which the tick thread then shared
#: (doc/fleet.md, Performance).
NO_PUBLISHER_EVENTS = PublisherEventCallbacks(use_default_callbacks=False)
NO_SUBSCRIPTION_EVENTS = SubscriptionEventCallbacks(use_default_callbacks=False)


def event_kwargs(events: bool, subscription: bool = False) -> dict[str, Any]:
    """Return create_publisher / create_subscription keywords: rclpy's defaults, or none."""
    if events:
        return {}
    return {'event_callbacks': NO_SUBSCRIPTION_EVENTS if subscription else NO_PUBLISHER_EVENTS}


#: Per-tick fields of the serialised messages (PatchedMessage): the header stamp, ...
STAMP_FIELDS = (('header.stamp.sec', 'i'), ('header.stamp.nanosec', 'I'))


def pose_fields(prefix: str) -> tuple[tuple[str, str], ...]:
    """Return the position x, y and orientation x, y, z, w fields of a Pose at ``prefix``."""
    return tuple((prefix + name, 'd') for name in ('position.x', 'position.y', 'orientation.x',
                                                   'orientation.y', 'orientation.z',
                                                   'orientation.w'))


#: ... and, in this order, what a tick writes into Odometry, PoseStamped and cmd_vel_applied.
ODOM_FIELDS = STAMP_FIELDS + pose_fields('pose.pose.') + (
    ('twist.twist.linear.x', 'd'), ('twist.twist.linear.y', 'd'), ('twist.twist.angular.z', 'd'))
POSE_FIELDS = STAMP_FIELDS + pose_fields('pose.')
APPLIED_FIELDS = STAMP_FIELDS + tuple(
    (f'twist.{name}', 'd') for name in ('linear.x', 'linear.y', 'angular.z'))
#: ... and joint_states: the two wheels' angles, then their rates (names set per configuration).
JOINT_FIELDS = STAMP_FIELDS + (('position[0]', 'd'), ('position[1]', 'd'),
                               ('velocity[0]', 'd'), ('velocity[1]', 'd'))


class _PatchedArray:
    """A Float64MultiArray of a fixed length, serialised once, its data rewritten per publish."""

    def __init__(self, msg: Float64MultiArray, size: int) -> None:
        self.message = msg
        self._template = PatchTemplate(['d'] * size, self._serialise)

    def _serialise(self, values: list[float]) -> bytes:
        self.message.data = values
        return serialize_message(self.message)

    @property
    def template(self) -> PatchTemplate:
        """Return the sentinel patcher (its bytes and the fields' offsets)."""
        return self._template

    def with_values(self, values: list[float]) -> Any:
        """Return what to publish: the bytes (or the message) with ``data = values``."""
        if self._template.ready:
            return self._template.render(*values)
        self.message.data = values
        return self.message


def tf_message_type(node: Any) -> Any:
    """Return tf2_msgs/TFMessage, or None (logged once per node) where it does not import."""
    try:
        from tf2_msgs.msg import TFMessage
    except ImportError:
        if not getattr(node, '_tf2_msgs_missing_logged', False):
            node._tf2_msgs_missing_logged = True
            node.get_logger().info(
                'tf2_msgs is not importable here: the odom -> base TF is not published '
                '(enable_odom_tf has no effect), nor the base -> scan transform on /tf_static '
                '(./robodyn setup builds tf2_msgs where cmake and a C++ compiler are '
                'installed); odom, pose and joint_states are published as usual')
        return None
    return TFMessage


#: What a tick writes into each transform of a TFMessage, in this order (one row per transform).
TF_FIELDS = STAMP_FIELDS + (('transform.translation.x', 'd'), ('transform.translation.y', 'd'),
                            ('transform.rotation.z', 'd'), ('transform.rotation.w', 'd'))


def tf_template(tf_message: Any, frames: list[tuple[str, str]]) -> PatchTemplate:
    """
    Return the patch template of a TFMessage of transforms between ``frames``.

    ``frames``: (frame_id, child_frame_id) of each transform. The template's fields are
    ``TF_FIELDS`` of the first transform, then of the second, ...: a single robot renders its
    one or two rows (``PatchTemplate.render``), a fleet all robots' rows at once
    (``patched.ScatteredFields``). Check ``ready``: when False the caller publishes the
    TFMessage itself.
    """
    from geometry_msgs.msg import TransformStamped
    transforms = []
    for frame_id, child_frame_id in frames:
        tf = TransformStamped()
        tf.header.frame_id = frame_id
        tf.child_frame_id = child_frame_id
        transforms.append(tf)
    message = tf_message(transforms=transforms)
    k = len(TF_FIELDS)

    def serialise(values: list[Any]) -> bytes:
        for row, tf in enumerate(transforms):
            sec, nanosec, tx, ty, rz, rw = values[row * k:(row + 1) * k]
            tf.header.stamp.sec, tf.header.stamp.nanosec = sec, nanosec
            tf.transform.translation.x, tf.transform.translation.y = tx, ty
            tf.transform.rotation.z, tf.transform.rotation.w = rz, rw
        return serialize_message(message)

    return PatchTemplate([code for _, code in TF_FIELDS] * len(transforms), serialise)


class RobotOutputs:
    """
    The publishers and reused messages of one robot.

    :param node: the rclpy node the publishers are created on (topic names relative to it).
    :param cfg: the node's configuration (frames, covariances, joints, which outputs).
    :param prefix: prepended to the topic names (a fleet's ``<name>/``; '' for one robot).
        The node publishes this robot's transforms (``transforms``: odom -> base and map ->
        odom) in its one TFMessage with the other robots'.
    :param events: the publishers get rclpy's default QoS event handlers (False: none, a
        fleet's robots, see ``NO_PUBLISHER_EVENTS``).
    """

    def __init__(self, node: Any, cfg: SimConfig, *, prefix: str = '',
                 events: bool = True) -> None:
        self._node = node
        kw = event_kwargs(events)
        self._odom_pub = node.create_publisher(Odometry, prefix + 'odom', QOS, **kw)
        self._pose_pub = node.create_publisher(PoseStamped, prefix + 'pose', QOS, **kw)
        self._joint_pub = node.create_publisher(JointState, prefix + 'joint_states', QOS, **kw)
        self._applied_pub = node.create_publisher(TwistStamped, prefix + 'cmd_vel_applied', QOS,
                                                  **kw)
        self._input_pub = node.create_publisher(Float64MultiArray, prefix + APPLIED_INPUT_TOPIC,
                                                QOS, **kw)
        # The stamp object of the unpatched TF's transforms (a message field holds a reference).
        self._stamp = Time()
        self._wheel_angle = [0.0, 0.0]  # [rad] left, right
        self._tf_msg = None
        self._map_tf = None
        self.configure(cfg)
        if cfg.enable_odom_tf:
            self._setup_tf(cfg)

    @property
    def transform(self) -> Any:
        """Return the reused TransformStamped a tick writes (None without TF)."""
        return self._tf_msg

    @property
    def transforms(self) -> list:
        """Return the reused transforms a tick writes: odom -> base, then map -> odom if on."""
        return [t for t in (self._tf_msg, self._map_tf) if t is not None]

    def remove(self) -> None:
        """Destroy this robot's publishers (a fleet's robot removed)."""
        for pub in (self._odom_pub, self._pose_pub, self._joint_pub, self._applied_pub,
                    self._input_pub):
            self._node.destroy_publisher(pub)

    def _setup_tf(self, cfg: SimConfig) -> None:
        """Make the reused odom -> base (and map -> odom) transforms of the node's TFMessage."""
        if tf_message_type(self._node) is None:
            return
        from geometry_msgs.msg import TransformStamped
        self._tf_msg = TransformStamped()
        self._tf_msg.header.stamp = self._stamp
        self._tf_msg.transform.rotation.w = 1.0
        if cfg.world.publish_map_odom_tf:
            # map -> odom, the second transform of the same message, with the same stamp.
            self._map_tf = TransformStamped()
            self._map_tf.header.stamp = self._stamp
            self._map_tf.transform.rotation.w = 1.0
        self._set_tf_frames(cfg)

    def configure(self, cfg: SimConfig) -> None:
        """Write a configuration's constant fields into new message templates."""
        robot = cfg.robot
        odom = Odometry()
        odom.header.frame_id = robot.odom_frame_id
        odom.child_frame_id = robot.base_frame_id
        odom.pose.covariance = list(cfg.pose_covariance)
        odom.twist.covariance = list(cfg.twist_covariance)
        pose = PoseStamped()
        pose.header.frame_id = robot.odom_frame_id
        applied = TwistStamped()
        applied.header.frame_id = robot.base_frame_id
        self._odom = PatchedMessage(odom, ODOM_FIELDS)
        self._pose = PatchedMessage(pose, POSE_FIELDS)
        self._applied = PatchedMessage(applied, APPLIED_FIELDS)
        label = applied_input_label(robot.model)
        size = label.count(',') + 1
        rows = Float64MultiArray()
        rows.layout.dim = [MultiArrayDimension(label=label, size=size, stride=size)]
        self._input = _PatchedArray(rows, size)
        joints = JointState()
        joints.name = list(cfg.joint_names)
        joints.position = [0.0, 0.0]
        joints.velocity = [0.0, 0.0]
        self._joints = PatchedMessage(joints, JOINT_FIELDS)
        self._set_tf_frames(cfg)
        self._model = robot.model
        self._dt = robot.dt
        self._joint_params = cfg.joint_params
        self._publish_pose = cfg.publish_pose
        self._publish_joints = cfg.publish_joint_states

    def _set_tf_frames(self, cfg: SimConfig) -> None:
        """Write the frame ids into the reused transform (once per configuration)."""
        if self._tf_msg is not None:
            self._tf_msg.header.frame_id = cfg.robot.odom_frame_id
            self._tf_msg.child_frame_id = cfg.robot.base_frame_id
        if self._map_tf is not None:
            self._map_tf.header.frame_id = cfg.world.map_frame_id
            self._map_tf.child_frame_id = cfg.robot.odom_frame_id

    def reset_wheels(self) -> None:
        """Zero the wheel angles (``~/reset``); call under the node's lock."""
        self._wheel_angle = [0.0, 0.0]

    def joint_state(self, result: TickResult) -> tuple[list[float], list[float]] | None:
        """
        Advance the wheel angles by one tick; return (positions, velocities), or None.

        None when joint_states are not published. Call under the node's lock.
        """
        if not self._publish_joints:
            return None
        if result.blocked:  # the step was not taken: the wheels did not turn
            rate_l = rate_r = 0.0
        else:
            rate_l, rate_r = wheel_rates(self._model, result.state, result.u_applied,
                                         self._joint_params)
        angle = self._wheel_angle
        angle[0] += rate_l * self._dt
        angle[1] += rate_r * self._dt
        return list(angle), [rate_l, rate_r]

    def publish_joints(self, sec: int, nanosec: int,
                       wheel: tuple[list[float], list[float]]) -> None:
        """Publish joint_states (wheel positions, velocities) stamped (sec, nanosec)."""
        (left, right), (rate_l, rate_r) = wheel
        self._joint_pub.publish(self._joints.with_values(sec, nanosec, left, right, rate_l,
                                                         rate_r))

    def publish(self, stamp_ns: int, result: TickResult,
                wheel: tuple[list[float], list[float]] | None) -> None:
        """Publish one tick's outputs stamped ``stamp_ns`` (joint_states if ``wheel``)."""
        sec, nanosec = divmod(stamp_ns, 1_000_000_000)  # what Time.to_msg() computes
        # odom, pose and the odom -> base TF are the wheel odometry (the true state while its
        # errors are off and map -> odom is the identity); ground_truth is node/world.py's.
        x, u = result.odom, result.u_applied
        px, py = x[0], x[1]
        vx, vy, wz = result.odom_twist
        qx, qy, qz, qw = yaw_to_quaternion(x[2])
        # Same field order as ODOM_FIELDS, POSE_FIELDS and APPLIED_FIELDS.
        self._odom_pub.publish(self._odom.with_values(sec, nanosec, px, py, qx, qy, qz, qw,
                                                      vx, vy, wz))
        if self._publish_pose:
            self._pose_pub.publish(self._pose.with_values(sec, nanosec, px, py, qx, qy, qz, qw))
        # The applied body twist is the truth's (odom's twist is what the wheels measured).
        self._applied_pub.publish(self._applied.with_values(sec, nanosec, *result.twist))
        self._input_pub.publish(self._input.with_values(
            applied_input_row(stamp_ns, result.epoch, u)))
        if wheel is not None:
            self.publish_joints(sec, nanosec, wheel)
        tf = self._tf_msg  # written into the node's TFMessage (it holds the references)
        if tf is not None:
            stamp = self._stamp  # of the transforms
            stamp.sec = sec
            stamp.nanosec = nanosec
            tf.transform.translation.x = px
            tf.transform.translation.y = py
            tf.transform.rotation.z = qz
            tf.transform.rotation.w = qw
            if self._map_tf is not None:
                mx, my, myaw = result.map_to_odom
                t = self._map_tf.transform
                t.translation.x, t.translation.y = mx, my
                _, _, t.rotation.z, t.rotation.w = yaw_to_quaternion(myaw)


class FleetOutputs:
    """
    Every robot's per-tick messages of a fleet rendered together (see the module docstring).

    Built (under the node's lock) whenever the robots or their configurations change; a tick
    publishes with the instance it took, so it never mixes two configurations.

    Each message goes out through its publisher's rclpy handle, ``handle.publish_raw(bytes)``,
    what ``Publisher.publish(bytes)`` calls, without its type checks and without its
    ``with handle`` (the guard against the publisher's destruction during the call; two more
    C++ calls per message): the fleet destroys its robots' publishers only between ticks
    (``NodeFleet._in_tick``). At 1000 robots a tick renders some 5000 messages; those of
    topics without a subscription are not published (``_send``).

    :param outputs: the robots' RobotOutputs, in the fleet's order.
    :param tf_message: tf2_msgs/TFMessage, or None (no TF).
    :param tf_rows: for each robot, whether its transform is in the TFMessage.
    :param truths: for each robot, its ground truth's (template, publisher) (``WorldIO.truth``)
        or None (not published, or published by the robot's world); default: none.
    """

    def __init__(self, outputs: list[RobotOutputs], tf_message: Any,
                 tf_rows: list[bool], truths: list[Any] | None = None) -> None:
        self._outputs = list(outputs)
        self.ready = all(o._odom.serialised and o._pose.serialised and o._applied.serialised
                         and o._input.template.ready and o._joints.serialised
                         for o in outputs)
        if not self.ready or not outputs:
            self.ready = False
            return
        self._odom = PatchedBatch([o._odom.template for o in outputs])
        self._pose = PatchedBatch([o._pose.template for o in outputs])
        self._applied = PatchedBatch([o._applied.template for o in outputs])
        # cmd_input_applied rows have the model's input length: one batch per length.
        sizes: dict[int, list[int]] = {}
        for k, o in enumerate(outputs):
            sizes.setdefault(len(o._input.template.codes), []).append(k)
        self._inputs = [(index, size - len(HEADER_NAMES),
                         PatchedBatch([outputs[k]._input.template for k in index]))
                        for size, index in sizes.items()]
        # Per message kind, each robot's (subscription count, publish) of its rclpy handle.
        self._odom_targets = [_target(o._odom_pub) for o in outputs]
        self._pose_targets = [_target(o._pose_pub) if o._publish_pose else _NOWHERE
                              for o in outputs]
        self._applied_targets = [_target(o._applied_pub) for o in outputs]
        self._input_targets = [_target(o._input_pub) for o in outputs]
        #: The robots publishing joint_states, and their templates in one batch.
        self._joint_index = [k for k, o in enumerate(outputs) if o._publish_joints]
        self._joints = PatchedBatch([outputs[k]._joints.template for k in self._joint_index]) \
            if self._joint_index else None
        self._joint_targets = [_target(outputs[k]._joint_pub) for k in self._joint_index]
        truths = [None] * len(outputs) if truths is None else list(truths)
        #: The robots whose ground truth this publishes (the others' worlds publish theirs).
        self.truth_rows = [k for k, t in enumerate(truths) if t is not None]
        self.truth_set = frozenset(self.truth_rows)
        self._truth = PatchedBatch([truths[k][0] for k in self.truth_rows]) \
            if self.truth_rows else None
        self._truth_targets = [_target(truths[k][1]) for k in self.truth_rows]
        # Per kind, the robots' topics found subscribed (published without asking again);
        # forgotten every RECHECK_TICKS ticks, so a topic left by its subscribers is asked
        # (and skipped) again.
        self._listened = {kind: [False] * len(getattr(self, kind)) for kind in (
            '_odom_targets', '_pose_targets', '_applied_targets', '_input_targets',
            '_joint_targets', '_truth_targets')}
        self._ticks = 0
        self._tf_index = [k for k, on in enumerate(tf_rows) if on]
        self._tf = None
        if tf_message is not None and self._tf_index:
            self._tf = self._tf_template(tf_message, [outputs[k] for k in self._tf_index])
            self.ready = self._tf is not None

    def _tf_template(self, tf_message: Any, outputs: list[RobotOutputs]) -> Any:
        """
        Return the TFMessage of these robots' transforms as ScatteredFields, or None.

        Each robot's odom -> base row, followed by its map -> odom row if it publishes one;
        ``_base_rows`` / ``_map_rows`` are their rows, ``_map_index`` the robots of the latter.
        """
        frames, base, maps, index = [], [], [], []
        for k, o in enumerate(outputs):
            for t in o.transforms:
                (base if t is o.transform else maps).append(len(frames))
                frames.append((t.header.frame_id, t.child_frame_id))
            if o._map_tf is not None:
                index.append(self._tf_index[k])
        self._base_rows, self._map_rows, self._map_index = base, maps, index
        template = tf_template(tf_message, frames)
        if not template.ready:
            return None
        return ScatteredFields(template.data, template.codes[:len(TF_FIELDS)], template.offsets)

    def _tf_values(self, sec: int, nanosec: int, px: Any, py: Any, qz: Any, qw: Any,
                   results: Any) -> tuple:
        """Return the TFMessage's field columns: every odom -> base, then map -> odom row."""
        index = self._tf_index
        if not self._map_rows:
            return sec, nanosec, px[index], py[index], qz[index], qw[index]
        columns = np.empty((4, self._tf.rows))
        columns[:, self._base_rows] = px[index], py[index], qz[index], qw[index]
        place = results.rows('map_to_odom', 3)[self._map_index]
        quats = [yaw_to_quaternion(yaw)[2:] for yaw in place[:, 2].tolist()]
        columns[:, self._map_rows] = (place[:, 0], place[:, 1],
                                      *np.array(quats, dtype=float).reshape(-1, 2).T)
        return (sec, nanosec, *columns)

    def publish(self, stamp_ns: int, results: Any,
                wheels: list[tuple[list[float], list[float]] | None], tf_pub: Any) -> None:
        """
        Publish one tick of every robot (``results`` and ``wheels`` in the fleet's order).

        ``results`` is the tick's ``core.fleet.FleetTick``, read as arrays (``rows``,
        ``column``). Every robot's odom, then pose, cmd_vel_applied, cmd_input_applied and
        joint_states; then the TFMessage; then the ground truths of ``truth_rows``. A message
        goes only to a topic with a matched subscription (``_send``).
        """
        sec, nanosec = divmod(stamp_ns, 1_000_000_000)  # what Time.to_msg() computes
        self._ticks += 1
        if self._ticks % RECHECK_TICKS == 0:
            for flags in self._listened.values():
                flags[:] = [False] * len(flags)
        # odom, pose and TF are the wheel odometry; cmd_vel_applied the truth's body twist.
        pose = results.rows('odom', 3)
        quats = np.array([yaw_to_quaternion(yaw) for yaw in pose[:, 2].tolist()],
                         dtype=float).reshape(-1, 4)
        px, py, qx, qy, qz, qw = pose[:, 0], pose[:, 1], *quats.T
        odom_twist = results.rows('odom_twist', 3)
        twist = results.rows('twist', 3)
        self._send('_odom_targets', self._odom.render(
            (sec, nanosec, px, py, qx, qy, qz, qw, *odom_twist.T)))
        self._send('_pose_targets', self._pose.render((sec, nanosec, px, py, qx, qy, qz, qw)))
        self._send('_applied_targets', self._applied.render((sec, nanosec, *twist.T)))
        inputs: list[Any] = [None] * len(self._outputs)
        epochs = results.column('epoch').tolist()
        for index, width, batch in self._inputs:
            u = results.rows('u_applied', width).tolist()
            rows = np.array([applied_input_row(stamp_ns, epochs[k], u[k]) for k in index],
                            dtype=float)
            for k, data in zip(index, batch.render(tuple(rows.T))):
                inputs[k] = data
        self._send('_input_targets', inputs)
        if self._joints is not None:
            self._publish_joints(sec, nanosec, [wheels[k] for k in self._joint_index])
        if self._tf is not None and tf_pub.get_subscription_count():
            self._tf.write(self._tf_values(sec, nanosec, px, py, qz, qw, results))
            tf_pub.publish(self._tf.tobytes())
        if self._truth is not None:
            self._publish_truths(sec, nanosec, results.rows('state', 3)[self.truth_rows],
                                 twist[self.truth_rows])

    def _send(self, kind: str, messages: list[Any]) -> None:
        """
        Publish each robot's message (bytes) of a kind if its topic has a subscription.

        The per-tick outputs are volatile (QOS, TF_QOS): a subscription matched later never
        gets a message published before it, so a message published to no subscription reaches
        nobody, and skipping it changes nothing any subscriber sees. A topic not found
        subscribed is asked at every tick (asking is cheaper than publishing: doc/fleet.md);
        one found subscribed is published without asking until the flags are forgotten.
        """
        listened = self._listened[kind]
        for k, ((count, publish_raw), data) in enumerate(zip(getattr(self, kind), messages)):
            if listened[k]:
                publish_raw(data)
            elif count():
                listened[k] = True
                publish_raw(data)

    def _publish_joints(self, sec: int, nanosec: int, wheels: list) -> None:
        """Publish the joint_states (wheel angles, rates) of the robots of ``_joint_index``."""
        angles = np.array([wheel[0] for wheel in wheels], dtype=float).reshape(-1, 2)
        rates = np.array([wheel[1] for wheel in wheels], dtype=float).reshape(-1, 2)
        self._send('_joint_targets', self._joints.render(
            (sec, nanosec, angles[:, 0], angles[:, 1], rates[:, 0], rates[:, 1])))

    def _publish_truths(self, sec: int, nanosec: int, state: np.ndarray,
                        twist: np.ndarray) -> None:
        """Publish the ground truths (the true state, the body twist) of the truth rows."""
        quats = np.array([yaw_to_quaternion(yaw) for yaw in state[:, 2].tolist()],
                         dtype=float).reshape(-1, 4)
        self._send('_truth_targets', self._truth.render(
            (sec, nanosec, state[:, 0], state[:, 1], *quats.T, *twist.T)))


def _target(publisher: Any) -> tuple[Any, Any]:
    """
    Return (the matched subscription count, publish bytes) of a publisher's rclpy handle.

    Through the handle, without ``Publisher``'s ``with handle`` guard: the fleet destroys its
    robots' publishers only between ticks (see ``FleetOutputs``).
    """
    handle = publisher.handle
    return handle.get_subscription_count, handle.publish_raw


def _nobody() -> int:
    """Return 0 subscriptions (a robot whose output of that kind is off)."""
    return 0


#: The target of an output a robot does not publish (its pose with publish_pose off).
_NOWHERE = (_nobody, None)
#: A fleet asks again, after this many ticks, whether its robots' subscribed topics still are.
RECHECK_TICKS = 50
