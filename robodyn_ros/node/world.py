"""
sim_node's world: the map in and out, the laser scan, ground truth and map -> odom.

Geometry is ``robodyn_ros.core.world`` (grid, ray casting, collisions), the map file is read
by ``robodyn_ros.maps``; this module converts messages and publishes:

- ``map`` (nav_msgs/OccupancyGrid, reliable, transient local, depth 1, as map_server): the
  map loaded from the ``map`` parameter, published once (a late subscriber still gets it).
  Without a map file the node subscribes to ``map`` instead (transient local, so it gets the
  map of a map_server started before or after it) and takes every new map.
- ``scan`` (sensor_msgs/LaserScan): every ``scan_every``-th tick, stamped with the tick,
  ray-cast from the true pose through the scanner mount, in ``scan_frame_id``.
- ``ground_truth`` (nav_msgs/Odometry): the true state each tick, in ``map_frame_id``.
- the map -> odom transform (for the node's /tf), with the tick stamp.
"""

from __future__ import annotations

from array import array
from typing import Any

from nav_msgs.msg import OccupancyGrid as OccupancyGridMsg, Odometry
import numpy as np
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import LaserScan

from .outputs import ODOM_FIELDS
from .params import ParamError, SimConfig
from .patched import PatchedMessage
from ..core.errors import CoreError
from ..core.frames import quaternion_to_yaw, yaw_to_quaternion
from ..core.world import OccupancyGrid, scan
from ..maps import load_map, MapFileError

#: map_server's QoS for the map: the last map kept for subscribers that come later.
MAP_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
SCAN_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


def grid_to_message(grid: OccupancyGrid, frame_id: str) -> OccupancyGridMsg:
    """Return the nav_msgs/OccupancyGrid of a core grid (stamp left for the caller)."""
    msg = OccupancyGridMsg()
    msg.header.frame_id = frame_id
    info = msg.info
    info.resolution = float(grid.resolution)
    info.width, info.height = grid.width, grid.height
    x0, y0, yaw = grid.origin
    info.origin.position.x, info.origin.position.y = x0, y0
    _, _, info.origin.orientation.z, info.origin.orientation.w = yaw_to_quaternion(yaw)
    msg.data = array('b', grid.values().tobytes())
    return msg


def grid_from_message(msg: OccupancyGridMsg) -> OccupancyGrid:
    """
    Return the core grid of a nav_msgs/OccupancyGrid (a cell is occupied at value 100).

    :raises CoreError: a size that does not match the data, a bad resolution or origin.
    """
    info = msg.info
    p, q = info.origin.position, info.origin.orientation
    try:
        yaw = quaternion_to_yaw(q.x, q.y, q.z, q.w)
    except ValueError as exc:
        raise CoreError(f'map origin orientation: {exc}') from None
    data = np.frombuffer(bytes(array('b', msg.data)), dtype=np.int8)
    return OccupancyGrid.from_values(data, int(info.width), int(info.height),
                                     float(info.resolution), (p.x, p.y, yaw))


class WorldIO:
    """
    The world topics of one sim_node (see the module docstring).

    :param node: the SimNode (publishers, subscriptions and logging are created on it; its
        ``lock`` guards the engine).
    :param cfg: its configuration; ``cfg.world`` says what to load and publish.
    :param engine: the robot's TickEngine, given each map for its collisions.
    :raises ParamError: the map file cannot be used (one line naming it and the problem).
    """

    def __init__(self, node: Any, cfg: SimConfig, engine: Any) -> None:
        self._node = node
        self._engine = engine
        world = cfg.world
        grid = None
        if world.map_path:
            try:
                grid, _ = load_map(world.map_path)
            except MapFileError as exc:
                raise ParamError(f"parameter 'map': {exc}") from None
            grid.clearance  # the ray caster's distance map, made before the first tick
            engine.set_grid(grid)
        self.grid = grid
        self._rng = np.random.default_rng(world.scan_noise_seed)
        self._scan_tick = 0
        self.scans = 0
        self.maps_received = 0
        self._map_pub = None
        if grid is not None:
            self._map_pub = node.create_publisher(OccupancyGridMsg, 'map', MAP_QOS)
            msg = grid_to_message(grid, world.map_frame_id)
            msg.header.stamp = node.get_clock().now().to_msg()
            msg.info.map_load_time = msg.header.stamp
            self._map_pub.publish(msg)
        else:
            node.create_subscription(OccupancyGridMsg, 'map', self._on_map, MAP_QOS)
        self._scan_pub = node.create_publisher(LaserScan, 'scan', SCAN_QOS) \
            if world.laser is not None else None
        self._truth_pub = node.create_publisher(Odometry, 'ground_truth', SCAN_QOS)
        self.configure(cfg)

    def configure(self, cfg: SimConfig) -> None:
        """Take a (live) configuration: frames and flags of the messages."""
        world = cfg.world
        self._world = world
        truth = Odometry()
        truth.header.frame_id = world.map_frame_id
        truth.child_frame_id = cfg.robot.base_frame_id
        self._truth = PatchedMessage(truth, ODOM_FIELDS)
        if world.laser is not None:
            spec = world.laser
            msg = LaserScan()
            msg.header.frame_id = world.scan_frame_id
            msg.angle_min = spec.angle_min
            msg.angle_max = spec.last_angle
            msg.angle_increment = spec.angle_increment
            msg.time_increment = 0.0
            msg.scan_time = world.scan_every / cfg.robot.publish_rate
            msg.range_min = spec.range_min
            msg.range_max = spec.range_max
            self._scan_msg = msg

    def _on_map(self, msg: OccupancyGridMsg) -> None:
        try:
            grid = grid_from_message(msg)
        except CoreError as exc:
            self._node.get_logger().warning(f'map ignored: {exc}')
            return
        grid.clearance  # the ray caster's distance map, made here rather than in a tick
        with self._node.lock:
            self.grid = grid
            self._engine.set_grid(grid)
        self.maps_received += 1
        self._node.get_logger().info(
            f'map received: {grid.width} x {grid.height} cells of {grid.resolution:g} m')

    def publish(self, stamp_ns: int, result: Any) -> None:
        """Publish a tick's ground truth and, on every scan_every-th tick, a scan."""
        sec, nanosec = divmod(stamp_ns, 1_000_000_000)
        x = result.state
        vx, vy, wz = result.twist
        world = self._world
        if world.publish_ground_truth:
            qx, qy, qz, qw = yaw_to_quaternion(x[2])
            self._truth_pub.publish(self._truth.with_values(sec, nanosec, x[0], x[1], qx, qy,
                                                            qz, qw, vx, vy, wz))
        grid = self.grid
        if self._scan_pub is None or grid is None:
            return
        self._scan_tick += 1
        if self._scan_tick < world.scan_every:
            return
        self._scan_tick = 0
        ranges = scan(grid, x[:3], world.laser, rng=self._rng)
        msg = self._scan_msg
        msg.header.stamp.sec = sec
        msg.header.stamp.nanosec = nanosec
        msg.ranges = array('f', ranges.astype(np.float32).tobytes())
        self._scan_pub.publish(msg)
        self.scans += 1

    def diagnostics(self) -> dict[str, Any]:
        """Return the world's diagnostic values."""
        grid = self.grid
        return {'map': f'{grid.width} x {grid.height} cells' if grid is not None else 'none',
                'scans published': self.scans}
