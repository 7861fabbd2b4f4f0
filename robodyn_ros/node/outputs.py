"""
What one robot publishes per tick: odom, pose, joint_states, the applied command and TF.

``RobotOutputs`` owns the publishers and the reused messages of one robot. ``configure(cfg)``
writes a configuration's constant fields (frame ids, covariances, joint names) into message
templates: Odometry, PoseStamped and cmd_vel_applied are serialised once per configuration
(``patched.PatchedMessage``), so a tick only writes its stamp, pose and twist into those
bytes. New templates each time, swapped in whole, so a tick in progress publishes the old
configuration or the new one, never a mix. ``joint_state(result)`` integrates the wheel
angles (call it under the node's lock, as ``reset_wheels``); ``publish(stamp_ns, result,
wheel)`` sends everything stamped ``stamp_ns`` (outside the lock: it never blocks on the
executor).

Message layouts (doc/node.md): odom's twist is the body twist in the body frame (REP-105);
cmd_vel_applied (TwistStamped, body frame) is the applied body twist only (``linear.x``,
``linear.y``, ``angular.z``; the other fields zero); cmd_input_applied (Float64MultiArray) is
the raw model input u and the reset epoch, laid out by ``core.applied`` (labelled, stamped).
"""

from __future__ import annotations

from typing import Any

from geometry_msgs.msg import PoseStamped, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from robodyn_ros.cdr_patch import PatchTemplate
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from .params import SimConfig
from .patched import PatchedMessage
from ..core.applied import applied_input_label, applied_input_row, APPLIED_INPUT_TOPIC
from ..core.commands import wheel_rates
from ..core.engine import TickResult
from ..core.frames import yaw_to_quaternion

__all__ = ['QOS', 'STAMP_FIELDS', 'pose_fields', 'ODOM_FIELDS', 'POSE_FIELDS',
           'APPLIED_FIELDS', 'RobotOutputs']

#: QoS of every per-tick output and of the command inputs: reliable, keep-last 10.
QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)

#: tf2_ros's TransformBroadcaster QoS (DynamicBroadcasterQoS): reliable, keep-last 100, volatile.
TF_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)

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


class _PatchedArray:
    """A Float64MultiArray of a fixed length, serialised once, its data rewritten per publish."""

    def __init__(self, msg: Float64MultiArray, size: int) -> None:
        self.message = msg
        self._template = PatchTemplate(['d'] * size, self._serialise)

    def _serialise(self, values: list[float]) -> bytes:
        self.message.data = values
        return serialize_message(self.message)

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


class RobotOutputs:
    """
    The publishers and reused messages of one robot.

    :param node: the rclpy node the publishers are created on (topic names relative to it).
    :param cfg: the node's configuration (frames, covariances, joints, which outputs).
    :param prefix: prepended to the topic names (a fleet's ``<name>/``; '' for one robot).
    :param shared_tf: the node publishes this robot's transforms (``transforms``: odom ->
        base and map -> odom) in one TFMessage with the other robots' (a fleet); else this
        robot publishes its own on /tf.
    """

    def __init__(self, node: Any, cfg: SimConfig, *, prefix: str = '',
                 shared_tf: bool = False) -> None:
        self._node = node
        self._odom_pub = node.create_publisher(Odometry, prefix + 'odom', QOS)
        self._pose_pub = node.create_publisher(PoseStamped, prefix + 'pose', QOS)
        self._joint_pub = node.create_publisher(JointState, prefix + 'joint_states', QOS)
        self._applied_pub = node.create_publisher(TwistStamped, prefix + 'cmd_vel_applied', QOS)
        self._input_pub = node.create_publisher(Float64MultiArray, prefix + APPLIED_INPUT_TOPIC,
                                                QOS)
        self._joints = JointState()
        # One stamp object shared by joint_states and TF (a message field holds a reference).
        self._stamp = self._joints.header.stamp
        self._wheel_angle = [0.0, 0.0]  # [rad] left, right
        self._tf = None
        self._tf_msg = None
        self._shared_tf = shared_tf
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
        if self._tf is not None:
            self._node.destroy_publisher(self._tf)

    def _setup_tf(self, cfg: SimConfig) -> None:
        """Publish the odom -> base transform on /tf ourselves, as tf2_ros's broadcaster does."""
        tf_message = tf_message_type(self._node)
        if tf_message is None:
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
        if self._shared_tf:
            return
        # The message holds references to the reused transforms: a tick writes them.
        self._tf_batch = tf_message(transforms=self.transforms)
        self._tf = self._node.create_publisher(tf_message, '/tf', TF_QOS)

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
        self._joints.name = list(cfg.joint_names)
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
        stamp = self._stamp  # of joint_states and TF
        stamp.sec = sec
        stamp.nanosec = nanosec
        if wheel is not None:
            self._joints.position = wheel[0]
            self._joints.velocity = wheel[1]
            self._joint_pub.publish(self._joints)
        tf = self._tf_msg
        if tf is not None:
            tf.transform.translation.x = px
            tf.transform.translation.y = py
            tf.transform.rotation.z = qz
            tf.transform.rotation.w = qw
            if self._map_tf is not None:
                mx, my, myaw = result.map_to_odom
                t = self._map_tf.transform
                t.translation.x, t.translation.y = mx, my
                _, _, t.rotation.z, t.rotation.w = yaw_to_quaternion(myaw)
            if self._tf is not None:
                self._tf.publish(self._tf_batch)
