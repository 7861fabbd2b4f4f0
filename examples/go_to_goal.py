"""
A proportional go-to-goal controller: ``odom`` in, ``cmd_vel`` out, goals on ``goal_pose``.

One command per odometry message: v = k_linear d cos(e), omega = k_angular e, with d the
distance to the goal and e the heading error (both from the odometry pose), v clipped to
``max_speed``; at the goal (d < ``tolerance``) it stops. Goals are geometry_msgs/PoseStamped
in the odometry frame. A plain rclpy node, as a user writes one:

    python3 examples/go_to_goal.py --ros-args -p k_angular:=2.0
"""

import math

from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import Odometry
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node


class GoToGoal(Node):
    """Drive straight at the latest goal, turning in proportion to the heading error."""

    def __init__(self):
        """Declare the gains and connect the topics."""
        super().__init__('go_to_goal')
        self.k_linear = self.declare_parameter('k_linear', 1.0).value  # [1/s]
        self.k_angular = self.declare_parameter('k_angular', 2.0).value  # [1/s]
        self.max_speed = self.declare_parameter('max_speed', 0.5).value  # [m/s]
        self.tolerance = self.declare_parameter('tolerance', 0.05).value  # [m]
        self.goal = None
        self.cmd = self.create_publisher(Twist, 'cmd_vel', 10)
        self.create_subscription(PoseStamped, 'goal_pose', self.on_goal, 10)
        self.create_subscription(Odometry, 'odom', self.on_odom, 10)

    def on_goal(self, msg):
        """Take a new goal (x, y)."""
        self.goal = (msg.pose.position.x, msg.pose.position.y)

    def on_odom(self, msg):
        """Answer each odometry message with one command."""
        cmd = Twist()
        if self.goal is not None:
            p, q = msg.pose.pose.position, msg.pose.pose.orientation
            yaw = math.atan2(2.0 * q.w * q.z, 1.0 - 2.0 * q.z * q.z)
            dx, dy = self.goal[0] - p.x, self.goal[1] - p.y
            distance = math.hypot(dx, dy)
            if distance > self.tolerance:
                error = math.atan2(math.sin(math.atan2(dy, dx) - yaw),
                                   math.cos(math.atan2(dy, dx) - yaw))
                speed = self.k_linear * distance * max(math.cos(error), 0.0)
                cmd.linear.x = min(speed, self.max_speed)
                cmd.angular.z = self.k_angular * error
        self.cmd.publish(cmd)


def main():
    """Run the controller until Ctrl-C."""
    rclpy.init()
    node = GoToGoal()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
