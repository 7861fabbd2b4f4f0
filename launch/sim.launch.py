"""
Start robodyn_ros sim_node with a chosen config.

    ros2 launch robodyn_ros sim.launch.py                          # config/diff_drive.yaml
    ros2 launch robodyn_ros sim.launch.py config:=unicycle         # config/unicycle.yaml
    ros2 launch robodyn_ros sim.launch.py config:=fleet            # six robots in one node
    ros2 launch robodyn_ros sim.launch.py params_file:=/path/my.yaml namespace:=robot1
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare


def generate_launch_description() -> LaunchDescription:
    """Describe the launch: arguments config, params_file, namespace, use_sim_time."""
    config = LaunchConfiguration('config')
    # A flat list in every substitution: Jazzy's launch 3.4.0 takes no list nested in one.
    default_params = [
        PathJoinSubstitution([FindPackageShare('robodyn_ros'), 'config', config]), '.yaml']
    return LaunchDescription([
        DeclareLaunchArgument(
            'config', default_value='diff_drive',
            description='Name of a shipped config: diff_drive, unicycle, bicycle or fleet (a '
                        'mixed fleet of diff_drive and bicycle robots in one node).'),
        DeclareLaunchArgument(
            'params_file', default_value=default_params,
            description='Parameters file (default: the shipped config named by config).'),
        DeclareLaunchArgument('namespace', default_value='', description='Node namespace.'),
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              description='Follow an external /clock.'),
        Node(
            package='robodyn_ros', executable='sim_node', name='robodyn_sim',
            namespace=LaunchConfiguration('namespace'), output='screen', emulate_tty=True,
            parameters=[LaunchConfiguration('params_file'),
                        {'use_sim_time': LaunchConfiguration('use_sim_time')}]),
    ])
