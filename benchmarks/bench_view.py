"""
Benchmark the live view: the node's tick beside it, and how fast every client gets every pose.

    ./robodyn bench bench_view [--sizes 1,100] [--rate 50] [--clients 5] [--window 5] [--all]

Per fleet size N (unicycles of ``bench_fleet_node``, timeout off, so every tick steps and
publishes every robot), three phases on one private domain:

- ``node alone``: sim_node, nothing else (the floor of this run);
- ``+ view``: the installed ``view`` beside it, no client;
- ``+ view, K clients``: K Foxglove WebSocket clients (test_view's client, each in its own
  thread) subscribed to what the layout's 3D panel shows of a fleet: ``/scene``, ``/tf`` and
  ``/view/tf`` (``--all``: every channel the view advertises, each robot's topics too).

For each phase the node's achieved rate and worst tick period jitter p99 (its diagnostics), the
node's and the view's CPU [% of a core]; for the last phase, over every client and robot, the
age of each ``/scene`` pose on arrival (arrival wall time minus the odometry stamp: the view's
rate gate, its work and the WebSocket) p50 / p99 / max [ms], the share within 100 ms, and the
poses each client got per robot and second (``view_rate`` 10 Hz is the most). Prints tables;
asserts nothing. Say ``uptime`` beside the figures: the machine is shared.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import re
import sys
import threading
import time

from bench_fleet_node import Diags, fleet_yaml, summary
from benchtools import cpu_ns, table
import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent / 'test'))
import rosproc  # noqa: E402, I100
from test_view import Client, scene_poses  # noqa: E402


def window_figures(probe, diags, pids, window):
    """Spin through a window; return the node's figures and each process's CPU [%]."""
    probe.spin_for(2.0)
    diags.clear()
    c0, t0 = [cpu_ns(p) for p in pids], time.monotonic()
    probe.spin_for(window)
    wall = time.monotonic() - t0
    cpu = [(cpu_ns(p) - c) / (wall * 1e9) * 100 for p, c in zip(pids, c0)]
    return summary(diags.by_topic['diagnostics'], 0.0), cpu


def ages(clients, n, since):
    """Return (pose ages [ms], poses per robot per second per client) after ``since`` [s]."""
    out, rates = [], []
    for client in clients:
        kept = [(p, at) for p, at in zip(client.received.get('/scene', []),
                                         client.arrived.get('/scene', [])) if at >= since]
        count = len(out)
        for payload, at in kept:
            out += [(at - ns * 1e-9) * 1e3 for _, ns in scene_poses(payload)]
        if len(kept) > 1:
            rates.append((len(out) - count) / n / (kept[-1][1] - kept[0][1]))
    return np.array(out), rates


def bench(n, rate, k, window, every):
    """Run the three phases for a fleet of n robots at rate [Hz]; return the table rows."""
    path = fleet_yaml(n, rate)
    rows = []
    try:
        with rosproc.sim_session(params_files=[path], ready_topic=None) as (node, probe):
            diags = Diags(probe, ['diagnostics'])
            probe.wait_until(lambda: len(diags.by_topic['diagnostics']) >= 2, 60.0 + n * 0.1,
                             'diagnostics')
            figures, cpu = window_figures(probe, diags, [node.proc.pid], window)
            rows.append((n, 'node alone', figures, cpu + [float('nan')], None))
            with rosproc.RosProcess(probe.context.get_domain_id(), rosproc.exe_path('view'),
                                    params={'port': 0}) as view:
                view.wait_for_output('serving ws://')
                port = int(re.search(r'127\.0\.0\.1:(\d+)', view.output()).group(1))
                pids = [node.proc.pid, view.proc.pid]
                figures, cpu = window_figures(probe, diags, pids, window)
                rows.append((n, '+ view', figures, cpu, None))
                rows.append(with_clients(n, k, window, port, probe, diags, pids, every))
    finally:
        os.unlink(path)
    return rows


def with_clients(n, k, window, port, probe, diags, pids, every):
    """Connect k clients, subscribe them to everything; measure while they read."""
    import contextlib
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from tf2_msgs.msg import TFMessage
    floor = []  # the floor: the age of /tf on arrival at a plain rclpy subscriber, here
    probe.node.create_subscription(
        TFMessage, '/tf', lambda m: floor.append(time.time() - rosproc.stamp_seconds(
            m.transforms[0].header.stamp)), QoSProfile(depth=10,
                                                       reliability=ReliabilityPolicy.BEST_EFFORT))
    with contextlib.ExitStack() as stack:
        clients = [Client(stack, port) for _ in range(k)]
        for client in clients:
            client.read(60.0, lambda c=client: f'/r{n - 1}/odom' in c.channels)
            client.read(1.5)  # the rest of the graph poll that found it
            client.subscribe(*(client.channels if every else
                               [t for t in ('/scene', '/tf', '/view/tf') if t in client.channels]))
        threads = [threading.Thread(target=c.read, args=(window + 2.0,)) for c in clients]
        for thread in threads:
            thread.start()
        since = time.time() + 2.0  # what queued before the threads read is not counted
        figures, cpu = window_figures(probe, diags, pids, window)
        floor = np.array(floor[-int(window * 50):]) * 1e3
        for thread in threads:
            thread.join()
    return n, f'+ view, {k} clients', figures, cpu, (*ages(clients, n, since), floor)


def main():
    """Parse options, run, print."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--sizes', default='1,100')
    parser.add_argument('--rate', type=float, default=50.0)
    parser.add_argument('--clients', type=int, default=5)
    parser.add_argument('--window', type=float, default=5.0)
    parser.add_argument('--all', action='store_true', help='clients subscribe to everything')
    args = parser.parse_args()
    print(f'load average before: {os.getloadavg()}')
    rows = []
    for n in [int(s) for s in args.sizes.split(',')]:
        rows += bench(n, args.rate, args.clients, args.window, args.all)
    table(f'node tick at {args.rate:g} Hz beside the view', ['N', 'phase', 'ticks [Hz]',
          'jitter p99 [ms]', 'node CPU [%]', 'view CPU [%]'],
          [(n, what, f"{f['hz']:.1f}", f"{f['jit_p99']:.2f}", f'{cpu[0]:.0f}', f'{cpu[1]:.0f}')
           for n, what, f, cpu, _ in rows])
    lines = []
    for n, _, _, _, got in rows:
        if got is not None:
            poses, rates, floor = got
            for what, a in (('/scene pose, every client', poses), ('floor: /tf, rclpy', floor)):
                if len(a):
                    lines.append((n, what, len(a), f'{np.percentile(a, 50):.1f}',
                                  f'{np.percentile(a, 99):.1f}', f'{a.max():.1f}',
                                  f'{np.mean(a <= 100.0):.1%}', f'{min(rates):.1f}..'
                                  f'{max(rates):.1f}' if rates and what[0] == '/' else '-'))
    table('age on arrival (arrival wall time - odometry stamp)', ['N', 'what', 'count',
          'p50 [ms]', 'p99 [ms]', 'max [ms]', '<= 100 ms', 'poses per robot and s'], lines)
    print(f'load average after: {os.getloadavg()}')


if __name__ == '__main__':
    main()
