"""
Log and service floods (issue 9, item 7): lines logged per teleport, reset calls answered.

    ./robodyn bench bench_floods [--seconds 10] [--teleport-rate 1000] [--reset-rate 1200]
                                 [--exe-dir DIR]

Two runs, each against its own sim_node (unicycle, 50 Hz) on a private domain:

- teleport flood: ``initialpose`` at --teleport-rate for --seconds; counted: the node's
  "teleported" log lines, and whether the last pose sent is where the odometry ends up;
- mixed flood: ``~/reset`` calls at --reset-rate (call_async, never waiting) and teleports at
  --teleport-rate for --seconds; counted: calls sent, calls answered within 20 s after the
  flood, the node's "reset to" and "teleported" lines. Once with a default-QoS client (keep
  last 10: its own request writer and response reader may drop under a flood), once with a
  keep-all client (every loss is then the server's).

``--exe-dir`` runs another checkout's sim_node (before / after). Prints a table; asserts nothing.
"""

from __future__ import annotations

import argparse
import math
import pathlib
import sys
import time

from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from rclpy.qos import HistoryPolicy, qos_profile_services_default, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent / 'test'))
import rosproc  # noqa: E402, I100


def _pose(k: int) -> PoseWithCovarianceStamped:
    msg = PoseWithCovarianceStamped()
    msg.header.frame_id = 'odom'
    msg.pose.pose.position.x = 0.001 * k
    msg.pose.pose.orientation.w = 1.0
    return msg


def _flood(exe: str | None, seconds: float, teleport_rate: float, reset_rate: float,
           keep_all: bool = False) -> dict:
    params = {'model': 'unicycle', 'enable_odom_tf': False, 'publish_joint_states': False}
    with rosproc.sim_session(params, exe=exe) as (proc, probe):
        pub = probe.publisher('initialpose', PoseWithCovarianceStamped)
        probe.wait_for_subscriber('initialpose', PoseWithCovarianceStamped)
        qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE) \
            if keep_all else qos_profile_services_default
        client = probe.node.create_client(Trigger, '/robodyn_sim/reset', qos_profile=qos)
        probe.wait_until(client.service_is_ready, 10.0, 'the reset service')
        futures = []
        sent = 0
        start = time.monotonic()
        next_pose = next_reset = start
        while True:
            now = time.monotonic()
            if now - start >= seconds:
                break
            if teleport_rate > 0 and now >= next_pose:
                pub.publish(_pose(sent))
                sent += 1
                next_pose += 1.0 / teleport_rate
            if reset_rate > 0 and now >= next_reset:
                futures.append(client.call_async(Trigger.Request()))
                next_reset += 1.0 / reset_rate
            probe.executor.spin_once(timeout_sec=0.0)
        end = time.monotonic() + 20.0
        while time.monotonic() < end and not all(f.done() for f in futures):
            probe.executor.spin_once(timeout_sec=0.01)
        answered = sum(1 for f in futures if f.done() and f.result() is not None)
        last_x = 0.001 * (sent - 1)
        at_last = False
        if reset_rate == 0 and sent:
            odoms = probe.subscribe('odom', Odometry)
            try:
                probe.wait_until(lambda: any(math.isclose(m.pose.pose.position.x, last_x)
                                             for m in odoms), 5.0, 'the last teleport')
                at_last = True
            except TimeoutError:
                pass
        out = proc.output()
    return {'teleports': sent, 'resets sent': len(futures), 'resets answered': answered,
            'teleport lines': out.count('teleported to'), 'reset lines': out.count('reset to'),
            'at last pose': at_last}


def main() -> None:
    """Run both floods and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seconds', type=float, default=10.0)
    parser.add_argument('--teleport-rate', type=float, default=1000.0)
    parser.add_argument('--reset-rate', type=float, default=1200.0)
    parser.add_argument('--exe-dir', default=None)
    opts = parser.parse_args()
    exe = str(pathlib.Path(opts.exe_dir) / 'sim_node') if opts.exe_dir else None
    rows = [('teleport flood', _flood(exe, opts.seconds, opts.teleport_rate, 0.0)),
            ('mixed flood', _flood(exe, opts.seconds, opts.teleport_rate, opts.reset_rate)),
            ('mixed, KEEP_ALL', _flood(exe, opts.seconds, opts.teleport_rate, opts.reset_rate,
                                       keep_all=True))]
    keys = list(rows[0][1])
    print(f'{"run":15s} ' + ' '.join(f'{k:>16s}' for k in keys))
    for name, row in rows:
        print(f'{name:15s} ' + ' '.join(f'{str(row[k]):>16s}' for k in keys))


if __name__ == '__main__':
    main()
