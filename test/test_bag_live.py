"""
Live pipeline: record a running sim_node, then regress the bag offline.

Guards the node-replay contract (doc/node.md, Timing) against the node as it is now, where the
golden bags guard it against the node as it was when they were recorded.
"""

import signal
import subprocess
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist
import pytest
from rclpy.duration import Duration
from robodyn_ros.bag import BagReader
import rosproc
from rosproc import diagnostic_values

REPO = rosproc.REPO


@pytest.mark.dds
def test_record_sim_node_and_regress(tmp_path):
    bag = tmp_path / 'live'
    params = tmp_path / 'params.yaml'
    params.write_text((REPO / 'config' / 'unicycle.yaml').read_text()
                      + '    process_noise_std: [0.001, 0.001, 0.002]\n    noise_seed: 3\n')
    with rosproc.allocate_domain() as lease, rosproc.Probe(lease.domain_id) as probe:
        domain = lease.domain_id
        with rosproc.RosProcess(domain, params_files=[str(params)]) as node:
            # Start recording mid-run: the replay must align the noise stream by itself.
            from nav_msgs.msg import Odometry
            probe.wait_for('/odom', Odometry, timeout=30.0, count=20)
            rec = rosproc.RosProcess(domain, rosproc.exe_path('record'), args=[
                '-o', str(bag), '-s', 'sqlite3', '--params-file', str(params),
                'cmd_vel', 'cmd_vel_applied', 'cmd_input_applied', 'odom',
                '--type', 'cmd_vel:=geometry_msgs/msg/Twist',
                '--type', 'cmd_vel_applied:=geometry_msgs/msg/TwistStamped',
                '--type', 'cmd_input_applied:=std_msgs/msg/Float64MultiArray',
                '--type', 'odom:=nav_msgs/msg/Odometry'])
            with rec:
                rec.wait_for_output('recording', 30.0)
                pub = probe.publisher('/cmd_vel', Twist)
                probe.wait_until(lambda: pub.get_subscription_count() >= 2, 30.0,
                                 'node and recorder on cmd_vel')
                # A writer-side match does not mean the reader has matched too (a slow
                # machine lost the first commands that way). Zero commands until the node
                # counts one prove its reader works, and move nothing whoever drops them.
                diagnostics = probe.subscribe('/diagnostics', DiagnosticArray)
                warm_up_deadline = time.monotonic() + 30.0
                while not any(int(diagnostic_values(d)['commands accepted']) > 0
                              for d in diagnostics):
                    assert time.monotonic() < warm_up_deadline, 'node never took a command'
                    pub.publish(Twist())
                    probe.spin_for(0.05)
                # Every matched reader (the recorder's too) acknowledged the warm-up.
                assert pub.wait_for_all_acked(Duration(seconds=10.0)), 'warm-up not acked'
                command = Twist()
                for i in range(30):  # 1.5 s of commands beyond the limits (|v| <= 0.75)
                    command.linear.x = 1.0
                    command.angular.z = 0.8 if i < 15 else -1.5
                    pub.publish(command)
                    probe.spin_for(0.05)
                probe.spin_for(0.8)  # the node times out and stops
                assert rec.stop(signal.SIGINT, timeout=20.0) == 0, rec.output()
            assert node.stop() == 0
    with BagReader(bag) as reader:
        assert reader.storage == 'sqlite3'
        assert reader.topic('/odom').message_count > 100
        commands = [reader.decode('geometry_msgs/msg/Twist', data).linear.x
                    for _, _, data in reader.messages(['/cmd_vel'])]
    # The recorder heard the warm-up too, so its reader was matched before the run began.
    assert commands[0] == 0.0 and commands.count(1.0) == 30, commands
    for command, expect in (('cmd_input_applied', 'cmd_input_applied: exact'),
                            ('cmd_vel', 'one-tick quantisation bound')):
        run = subprocess.run([sys.executable, '-m', 'robodyn_ros.cli.regress', str(bag),
                              '--command', command], capture_output=True, text=True,
                             timeout=120)
        assert run.returncode == 0, run.stdout + run.stderr
        assert expect in run.stdout and 'embedded in the bag' in run.stdout
