"""
The live view (``view``) beside a running sim_node, seen through the Foxglove WebSocket protocol.

One DDS scene: sim_node in the analytic room (scenes.py) and the installed ``view`` on a free
port. Clients speak the SDK's subprotocol (``foxglove.sdk.v1``) with the ``websockets``
library: JSON ``advertise`` / ``subscribe``, binary MessageData frames (opcode 1, subscription
id, log time, payload). The scene's protobuf is read by a wire-format reader written here with
the field numbers of the published foxglove schemas; the forwarded ROS messages by rclpy.
"""

import contextlib
import json
import re
import struct
import time

from geometry_msgs.msg import Twist, Vector3
from nav_msgs.msg import OccupancyGrid, Odometry
import numpy as np
import pytest
from rclpy.serialization import deserialize_message
import rosproc
from rosproc import stamp_nanoseconds
import scenes
from sensor_msgs.msg import LaserScan

websockets_sync = rosproc.import_optional('websockets.sync.client', 'websockets')
rosproc.import_optional('foxglove', 'foxglove-sdk')
SUBPROTOCOL = 'foxglove.sdk.v1'
V, W = 0.3, 0.6  # [m/s], [rad/s]: the driven arc
RADIUS = 0.2  # [m] the node's footprint, which the view asks it for


def varint(data, i):
    """Return (value, next index) of the protobuf varint at ``i``."""
    value = shift = 0
    while True:
        byte = data[i]
        value |= (byte & 0x7F) << shift
        i, shift = i + 1, shift + 7
        if byte < 0x80:
            return value, i


def fields(data):
    """Return {field number: [values]} of one protobuf message (doubles for 64-bit fields)."""
    out, i = {}, 0
    while i < len(data):
        key, i = varint(data, i)
        wire = key & 7
        if wire == 0:
            value, i = varint(data, i)
        elif wire == 1:
            value, i = struct.unpack_from('<d', data, i)[0], i + 8
        elif wire == 2:
            size, i = varint(data, i)
            value, i = data[i:i + size], i + size
        else:
            value, i = data[i:i + 4], i + 4
        out.setdefault(key >> 3, []).append(value)
    return out


def footprints(payload):
    """Return the diameters [m] of a foxglove.SceneUpdate's cylinders (robot footprints)."""
    return [fields(fields(cylinder)[2][0])[1][0] for entity in fields(payload).get(2, [])
            for cylinder in fields(entity).get(10, [])]  # entities; cylinders; size; size.x


def scene_poses(payload):
    """Return {(entity id, stamp ns): (x, y)} of a foxglove.SceneUpdate's arrows."""
    poses = {}
    for entity in fields(payload).get(2, []):  # SceneUpdate.entities
        entity = fields(entity)
        if 7 not in entity:  # SceneEntity.arrows: a robot body, not a trail
            continue
        stamp = fields(entity[1][0])  # Timestamp: sec 1, nsec 2
        ns = stamp.get(1, [0])[0] * 1_000_000_000 + stamp.get(2, [0])[0]
        position = fields(fields(fields(entity[7][0])[1][0]).get(1, [b''])[0])  # pose.position
        poses[entity[3][0].decode(), ns] = (position.get(1, [0.0])[0], position.get(2, [0.0])[0])
    return poses


def connect(clients, port, **options):
    """Open a connection in the ExitStack ``clients`` (closed without waiting for the view)."""
    return clients.enter_context(websockets_sync.connect(
        f'ws://127.0.0.1:{port}', subprotocols=[SUBPROTOCOL], close_timeout=0.1, **options))


class Client:
    """A Foxglove WebSocket client: the advertised channels, subscriptions, message frames."""

    def __init__(self, clients, port, **options):
        self.ws = connect(clients, port, **options)
        self.channels = {}  # topic -> advertised channel
        self.topics = {}  # subscription id -> topic
        self.received = {}  # topic -> [payload]
        self.arrived = {}  # topic -> [wall-clock time [s] of each payload's arrival]

    def read(self, seconds, until=None):
        """Take frames for up to ``seconds`` (or until ``until()`` holds)."""
        end = time.monotonic() + seconds
        while time.monotonic() < end and not (until and until()):
            try:
                frame = self.ws.recv(timeout=0.05)
            except TimeoutError:
                continue
            if isinstance(frame, str):
                message = json.loads(frame)
                for channel in message.get('channels', []) if message['op'] == 'advertise' else []:
                    self.channels[channel['topic']] = channel
            elif frame[0] == 1:  # MessageData
                (sub,) = struct.unpack_from('<I', frame, 1)
                self.received.setdefault(self.topics[sub], []).append(frame[13:])
                self.arrived.setdefault(self.topics[sub], []).append(time.time())

    def subscribe(self, *topics):
        """Subscribe to the named channels."""
        subs = []
        for topic in topics:
            sub = len(self.topics)
            self.topics[sub] = topic
            subs.append({'id': sub, 'channelId': self.channels[topic]['id']})
        self.ws.send(json.dumps({'op': 'subscribe', 'subscriptions': subs}))


@pytest.fixture(scope='module')
def scene(tmp_path_factory):
    """Run the node in the room, the view beside it on a free port: (probe, port, view, ...)."""
    map_yaml = scenes.write_room_map(tmp_path_factory.mktemp('room'))
    with contextlib.ExitStack() as clients, \
            rosproc.sim_session({'map': map_yaml, 'cmd_vel_timeout': 0.0,
                                 'footprint_radius': RADIUS}) as (_, probe), \
            rosproc.RosProcess(probe.context.get_domain_id(), rosproc.exe_path('view'),
                               params={'port': 0}) as view:
        view.wait_for_output('serving ws://')
        port = int(re.search(r'serving ws://127\.0\.0\.1:(\d+)', view.output()).group(1))
        yield probe, port, view, clients


def test_view_serves_the_run_to_every_client(scene):
    probe, port, view, clients = scene
    client = Client(clients, port)
    wanted = {'/odom', '/scan', '/map', '/scene', '/tf'}
    client.read(rosproc.DEADLINE, lambda: wanted <= set(client.channels))
    assert client.channels['/odom']['schemaEncoding'] == 'ros2msg'
    assert client.channels['/scene']['schemaName'] == 'foxglove.SceneUpdate'
    client.subscribe('/odom', '/scan', '/map', '/scene')
    others = [Client(clients, port) for _ in range(4)]  # 5 clients at once
    garbage = connect(clients, port)
    for frame in (b'\x02\xff\x00', '{not json', json.dumps({'op': 'subscribe'}),
                  json.dumps({'op': 'subscribe', 'subscriptions': [{'id': 0, 'channelId': 9999}]}),
                  json.dumps({'op': 'nonsense'})):
        garbage.send(frame)
    stuck = Client(clients, port, max_queue=1)  # subscribes to everything, then never reads
    stuck.read(rosproc.DEADLINE, lambda: '/scan' in stuck.channels)
    stuck.subscribe(*stuck.channels)
    for other in others:
        other.read(rosproc.DEADLINE, lambda o=other: '/scene' in o.channels)
        other.subscribe('/scene')

    odom = probe.subscribe('/odom', Odometry)
    probe.publish_for('/cmd_vel', Twist(linear=Vector3(x=V), angular=Vector3(z=W)), 3.0)
    probe.publish('/cmd_vel', Twist())
    client.read(5.0, lambda: len(client.received.get('/scene', [])) >= 25)
    for other in others:
        other.read(5.0, lambda o=other: len(o.received.get('/scene', [])) >= 10)
    probe.spin_for(0.5)

    truth = {stamp_nanoseconds(m.header.stamp): (m.pose.pose.position.x, m.pose.pose.position.y)
             for m in odom}
    shown = {}
    for payload in client.received['/scene']:
        shown.update(scene_poses(payload))
    matched = [(truth[ns], xy) for (robot, ns), xy in shown.items() if ns in truth]
    assert {robot for robot, _ in shown} == {'robot'}
    assert len(matched) >= 20, (len(matched), len(shown), len(truth))
    error = max(np.hypot(a[0] - b[0], a[1] - b[1]) for a, b in matched)
    assert error <= 1e-9
    assert max(abs(y) for (_, y), _ in matched) > 0.05  # an arc, not a line
    assert footprints(client.received['/scene'][-1]) == [2 * RADIUS]
    forwarded = [deserialize_message(p, Odometry) for p in client.received['/odom']]
    assert all(truth[stamp_nanoseconds(m.header.stamp)] == (m.pose.pose.position.x,
                                                            m.pose.pose.position.y)
               for m in forwarded if stamp_nanoseconds(m.header.stamp) in truth)

    scan = deserialize_message(client.received['/scan'][-1], LaserScan)
    assert len(scan.ranges) == 360 and scan.header.frame_id == 'base_scan'
    grid = deserialize_message(client.received['/map'][0], OccupancyGrid)
    occupied = np.array(grid.data).reshape(grid.info.height, grid.info.width) == 100
    assert np.array_equal(occupied, scenes.room_mask())
    for other in others:
        assert any(scene_poses(p) for p in other.received['/scene'])

    late = Client(clients, port)  # after the map was published: it still gets it
    late.read(rosproc.DEADLINE, lambda: '/map' in late.channels)
    late.subscribe('/map')
    late.read(rosproc.DEADLINE, lambda: '/map' in late.received)
    assert late.received['/map'][0] == client.received['/map'][0]
    assert view.returncode is None, view.output()
    assert view.stop() == 0, view.output()
