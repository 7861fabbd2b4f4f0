"""
Start-up and Ctrl-C of a fleet node with N robots, beside a bare rclpy floor (issue 12).

    ./robodyn bench bench_shutdown [--sizes 100,300,1000] [--rows fleet,floor,floor-fleet-order]

Per N, each row one process on its own leased ROS_DOMAIN_ID (localhost discovery), watched by
a probe (a second process's view: ``rosproc.Probe`` on the same domain):

- ``fleet``: the installed sim_node with N unicycles at 10 Hz (bench_fleet_node's file);
- ``floor``: a bare rclpy process (this script's child mode) creating what a fleet creates per
  robot: the 7 publishers (odom, pose, joint_states, cmd_vel_applied, cmd_input_applied,
  ground_truth, scan, the same types), the cmd_vel subscription on a second node, the
  initialpose subscription and the reset service; on SIGINT it destroys them with rclpy's own
  ``destroy_node`` (publishers first);
- ``floor-fleet-order``: the same, destroyed in the fleet's order (subscriptions, services,
  then publishers: node/fleet.py).

Columns: start-up [s] (start to the process's ready line: "fleet of N" / "created"), graph [s]
(start until the probe sees every robot's odom and cmd_vel), stop [s] (SIGINT to the exit),
gone [s] (SIGINT until the probe sees none of the robots' topics), the exit code, and the load
average when the row ended (2 shared cores: wall times follow the load). Asserts nothing.
"""

from __future__ import annotations

import argparse
import pathlib
import signal
import sys
import threading
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent / 'test'))
import rosproc  # noqa: E402, I100
from bench_fleet_node import fleet_yaml  # noqa: E402, I100

READY = {'fleet': 'fleet of ', 'floor': 'created '}


def run_floor(n: int, order: str) -> None:
    """Child mode: create a fleet's entities for n robots; on SIGINT destroy them, exit 0."""
    import rclpy
    from rclpy.node import Node
    from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped, Twist, TwistStamped
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import JointState, LaserScan
    from std_msgs.msg import Float64MultiArray
    from std_srvs.srv import Trigger
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    rclpy.init(signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = Node('bench_floor')
    commands = Node('bench_floor_commands', start_parameter_services=False)
    outputs = [(Odometry, 'odom'), (PoseStamped, 'pose'), (JointState, 'joint_states'),
               (TwistStamped, 'cmd_vel_applied'), (Float64MultiArray, 'cmd_input_applied'),
               (LaserScan, 'scan'), (Odometry, 'ground_truth')]
    t0 = time.perf_counter()
    subs = []
    for i in range(n):
        for msg_type, topic in outputs:
            node.create_publisher(msg_type, f'r{i}/{topic}', 10)
        subs.append((commands, commands.create_subscription(
            Twist, f'r{i}/cmd_vel', lambda _m: None, 10)))
        subs.append((node, node.create_subscription(
            PoseWithCovarianceStamped, f'r{i}/initialpose', lambda _m: None, 10)))
        node.create_service(Trigger, f'r{i}/reset', lambda _req, resp: resp)
    print(f'created {n} robots in {time.perf_counter() - t0:.2f} s', flush=True)
    stop.wait()
    t0 = time.perf_counter()
    if order == 'fleet':
        for owner, sub in subs:
            owner.destroy_subscription(sub)
        for service in list(node.services):
            node.destroy_service(service)
    commands.destroy_node()
    node.destroy_node()
    rclpy.try_shutdown()
    print(f'destroyed in {time.perf_counter() - t0:.2f} s', flush=True)


def robot_topics(probe: rosproc.Probe) -> set[str]:
    """Return the robots' topic names (``/r<k>/...``) in the probe's graph."""
    return {name for name, _ in probe.node.get_topic_names_and_types()
            if name[:2] == '/r' and name[2:3].isdigit()}


def measure(row: str, n: int) -> dict:
    """Start the row's process for n robots, stop it with SIGINT; return its figures."""
    me = pathlib.Path(__file__).resolve()
    with rosproc.allocate_domain() as lease, rosproc.Probe(lease.domain_id) as probe:
        if row == 'fleet':
            start = time.monotonic()
            proc = rosproc.RosProcess(lease.domain_id, params_files=[fleet_yaml(n, 10.0)])
        else:
            order = 'fleet' if row == 'floor-fleet-order' else 'rclpy'
            start = time.monotonic()
            proc = rosproc.RosProcess(lease.domain_id, sys.executable,
                                      args=[str(me), '--floor', str(n), '--order', order])
        with proc:
            proc.wait_for_output(READY['fleet' if row == 'fleet' else 'floor'], 600.0)
            ready = time.monotonic() - start
            wanted = {f'/r{i}/{t}' for i in range(n) for t in ('odom', 'cmd_vel')}
            probe.wait_until(lambda: wanted <= robot_topics(probe), 600.0, 'the robots')
            graph = time.monotonic() - start
            stopped = time.monotonic()
            proc.proc.send_signal(signal.SIGINT)
            gone = ended = None
            while gone is None or ended is None:
                if gone is None and not robot_topics(probe):
                    gone = time.monotonic() - stopped
                if ended is None and proc.returncode is not None:
                    ended = time.monotonic() - stopped
                assert time.monotonic() - stopped < 600.0, 'no exit in 600 s'
                probe.executor.spin_once(timeout_sec=0.02)
            rc = proc.returncode
            output = proc.output()
    load = pathlib.Path('/proc/loadavg').read_text().split()[:3]
    return {'row': row, 'n': n, 'startup': ready, 'graph': graph, 'stop': ended, 'gone': gone,
            'rc': rc, 'traceback': 'Traceback' in output, 'load': ' '.join(load)}


def main() -> None:
    """Run the rows and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--sizes', default='100,300,1000')
    parser.add_argument('--rows', default='fleet,floor,floor-fleet-order')
    parser.add_argument('--floor', type=int, default=None, help=argparse.SUPPRESS)
    parser.add_argument('--order', default='rclpy', help=argparse.SUPPRESS)
    opts, _ = parser.parse_known_args()  # a child gets --ros-args too
    if opts.floor is not None:
        run_floor(opts.floor, opts.order)
        return
    print(f'{"row":18s} {"N":>5s} {"start-up [s]":>12s} {"graph [s]":>9s} {"stop [s]":>8s} '
          f'{"gone [s]":>8s} {"rc":>3s}  load (1/5/15 min) at the end')
    for n in (int(v) for v in opts.sizes.split(',')):
        for row in opts.rows.split(','):
            r = measure(row, n)
            flag = ' TRACEBACK' if r['traceback'] else ''
            print(f'{row:18s} {n:5d} {r["startup"]:12.2f} {r["graph"]:9.2f} {r["stop"]:8.2f} '
                  f'{r["gone"]:8.2f} {r["rc"]:3d}  {r["load"]}{flag}', flush=True)


if __name__ == '__main__':
    main()
