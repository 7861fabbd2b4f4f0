"""
Every command input of a fleet robot, each on the robot's own topic.

Wheel speeds, a stamped cmd_vel, an Ackermann command and initialpose (test_node_fleet drives
fleet robots by Twist over DDS).

The fleet node is built in this process as ``main`` builds it (``SimNode``), with no driver:
the test ticks it itself at stamps it chooses, after a probe (its own context, same domain)
published each command and the node's reader acknowledged it. Each robot's applied input is
checked against the closed form written here, and the robots that were sent nothing stay at
rest.
"""

import math
import time

import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.time import Time
from robodyn_ros.node.sim_node import SimNode
from rosproc import allocate_domain, DEADLINE, deliver, import_optional, Probe, rclpy_context

pytestmark = pytest.mark.dds

DT_NS = 20_000_000  # 50 Hz
R, L = 0.033, 0.160  # [m] the burger's wheel radius and separation (the node's defaults)
WHEELBASE = 0.5  # [m]
PARAMS = {
    'robots': ['w', 'car', 'st'], 'cmd_vel_timeout': 0.0,
    'w.initial_pose.x': 1.0,  # diff_drive: wheel_speeds and initialpose
    'car.model': 'bicycle', 'car.command_type': 'ackermann', 'car.wheelbase': WHEELBASE,
    'st.cmd_vel_stamped': True,  # diff_drive driven by TwistStamped
}


@pytest.fixture(scope='module')
def fleet():
    """(node, probe, executor): the fleet node in-process and a probe on its domain."""
    with allocate_domain() as lease, Probe(lease.domain_id, 'fleet_inputs_probe') as probe, \
            rclpy_context(lease.domain_id) as context:
        node = SimNode(context=context, parameter_overrides=[
            Parameter(k, value=v) for k, v in PARAMS.items()])
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        try:
            yield node, probe, executor
        finally:
            executor.shutdown()
            node.destroy_node()


def send(probe, topic, msg):
    """Publish ``msg`` once its subscriber matched; return when the node's reader has it."""
    pub = probe.publisher(topic, type(msg))
    probe.wait_until(lambda: pub.get_subscription_count() > 0, DEADLINE, f'a reader of {topic}')
    pub.publish(msg)
    deliver(pub, DEADLINE)


def tick_until(node, probe, robot, stamp_ns):
    """
    Tick at successive stamps after ``stamp_ns`` until ``robot`` accepted a command.

    After the reader's ack the command is taken by the first tick; the deadline is for a
    delivery the ack wait gave up on (a loaded machine). Returns the last stamp.
    """
    engine = node.fleet.robots[robot].engine
    accepted = engine.counts.accepted
    deadline = time.monotonic() + DEADLINE
    while True:
        stamp_ns += DT_NS
        node.tick(Time(nanoseconds=stamp_ns))
        if engine.counts.accepted > accepted:
            return stamp_ns
        assert time.monotonic() < deadline, f'{robot} took no command'
        probe.spin_for(0.005)


def applied(node):
    """Return each robot's applied input."""
    return {name: robot.engine.u_applied for name, robot in node.fleet.robots.items()}


def test_each_robot_takes_its_own_input_kind_on_its_own_topic(fleet):
    from geometry_msgs.msg import TwistStamped
    from std_msgs.msg import Float64MultiArray
    ackermann = import_optional('ackermann_msgs.msg', 'ackermann_msgs')
    node, probe, _ = fleet
    t = 10 * 1_000_000_000
    left, right = 2.0, 5.0  # [rad/s]
    send(probe, '/w/wheel_speeds', Float64MultiArray(data=[left, right]))
    t = tick_until(node, probe, 'w', t)
    # diff_drive's input is (omega_r, omega_l); the others were sent nothing.
    assert applied(node) == {'w': [right, left], 'car': [0.0, 0.0], 'st': [0.0, 0.0]}
    drive = ackermann.AckermannDriveStamped()
    drive.drive.speed, drive.drive.steering_angle = 0.8, -0.3
    send(probe, '/car/ackermann_cmd', drive)
    t = tick_until(node, probe, 'car', t)
    # (v, phi) as given, in AckermannDrive's float32 fields.
    assert applied(node)['car'] == [float(np.float32(0.8)), float(np.float32(-0.3))]
    stamped = TwistStamped()  # a zero stamp counts as now
    stamped.twist.linear.x, stamped.twist.angular.z = 0.2, 1.5
    send(probe, '/st/cmd_vel', stamped)
    t = tick_until(node, probe, 'st', t)
    omega_r, omega_l = applied(node)['st']
    assert omega_r == pytest.approx((0.2 + 1.5 * L / 2) / R, rel=1e-12)
    assert omega_l == pytest.approx((0.2 - 1.5 * L / 2) / R, rel=1e-12)
    assert applied(node)['w'] == [right, left]  # held (timeout 0)


def test_initialpose_teleports_only_its_robot(fleet):
    from geometry_msgs.msg import PoseWithCovarianceStamped
    node, probe, executor = fleet
    car_before = node.fleet.robots['car'].engine.state
    pose = PoseWithCovarianceStamped()
    pose.header.frame_id = 'w/odom'
    pose.pose.pose.position.x, pose.pose.pose.position.y = -2.0, 3.0
    yaw = 0.7
    pose.pose.pose.orientation.z, pose.pose.pose.orientation.w = math.sin(yaw / 2), \
        math.cos(yaw / 2)
    send(probe, '/w/initialpose', pose)
    engine = node.fleet.robots['w'].engine
    deadline = time.monotonic() + DEADLINE
    while engine.state[0] != -2.0:  # the executor runs the node's initialpose callback
        assert time.monotonic() < deadline, 'w was not teleported'
        executor.spin_once(timeout_sec=0.05)
    x, y, theta = engine.state
    assert (x, y) == (-2.0, 3.0) and theta == pytest.approx(yaw, abs=1e-15)
    assert engine.u_applied == [0.0, 0.0]  # at rest
    assert node.fleet.robots['car'].engine.state == car_before
