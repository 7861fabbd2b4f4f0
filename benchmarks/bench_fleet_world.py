"""
Benchmark a fleet in a world in one sim_node: ticks held with the map, scans and collisions on.

    ./robodyn bench bench_fleet_world [--sizes 10] [--rate 50] [--scan-rate 10] [--window 5]

Per N, the installed sim_node runs N diff_drive robots (``robots``) on a grid in the sample
map's room (config/sample_map.yaml, 10 m x 8 m, 0.05 m cells), each with a 0.15 m footprint
(gated against the map and the other robots every tick), publishing ground_truth, a 360-beam
scan at ``--scan-rate`` that sees the other robots as discs, and map -> odom; the robots
drive slow circles (the timeout off: one command each, held), so the scans and the collision
checks run on moving robots. The floor in the same run: the same fleet with no world (no map,
no scan, no ground_truth, no footprint), so the difference is what the world costs.

Read from the node's diagnostics over the window (bench_fleet_node's readers): ticks held
(achieved / target rate), jitter p99, stepping and publishing p50 per tick, and the node
process's CPU per tick. Prints a table; asserts nothing (the machine is shared).
"""

from __future__ import annotations

import argparse
import os
import pathlib
import tempfile

from bench_fleet_node import Diags, measure, summary
from benchtools import cpu_figures, table
from geometry_msgs.msg import Twist
import rosproc  # bench_fleet_node put test/ on the path

SAMPLE_MAP = pathlib.Path(__file__).resolve().parent.parent / 'config' / 'sample_map.yaml'
# Free starts in the sample room: x in [-4, 1] (left of the box at x 2..3), y in [-3, 3],
# 1 m apart, clear of the pillar of radius 0.4 at (-2, -1.5).
STARTS = [(x, y) for y in (-3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0)
          for x in (-4.0, -3.0, -1.0, 0.0, 1.0) if (x + 2.0) ** 2 + (y + 1.5) ** 2 > 1.0]


def fleet_yaml(n: int, rate: float, scan_rate: float, world: bool) -> str:
    """Write a parameter file for a fleet of n diff_drive robots; return its path."""
    if n > len(STARTS):
        raise SystemExit(f'at most {len(STARTS)} robots fit the sample room here')
    names = [f'r{i}' for i in range(n)]
    lines = ['robodyn_sim:', '  ros__parameters:', f'    robots: [{", ".join(names)}]',
             '    model: diff_drive', f'    publish_rate: {float(rate)}',
             '    cmd_vel_timeout: 0.0', '    publish_joint_states: false']
    if world:
        lines += [f'    map: {SAMPLE_MAP}', '    publish_map_odom_tf: true',
                  '    footprint_radius: 0.15', f'    scan.rate: {float(scan_rate)}']
    else:
        lines += ['    publish_scan: false', '    publish_ground_truth: false']
    for name, (x, y) in zip(names, STARTS):
        lines += [f'    {name}:', f'      initial_pose: {{x: {x}, y: {y}}}']
    handle = tempfile.NamedTemporaryFile('w', prefix='fleet-world-', suffix='.yaml',
                                         delete=False)
    handle.write('\n'.join(lines) + '\n')
    handle.close()
    return handle.name


def bench(n: int, rate: float, scan_rate: float, window: float, world: bool) -> dict:
    """Run one fleet node; return its figures."""
    path = fleet_yaml(n, rate, scan_rate, world)
    try:
        with rosproc.sim_session(params_files=[path], ready_topic=None) as (proc, probe):
            diags = Diags(probe, ['diagnostics'])
            probe.wait_until(lambda: len(diags.by_topic['diagnostics']) >= 2, 60.0,
                             f'fleet of {n} diagnostics')
            circle = Twist()
            circle.linear.x, circle.angular.z = 0.1, 0.5  # a 0.2 m radius circle
            for i in range(n):
                probe.wait_for_subscriber(f'r{i}/cmd_vel', Twist)
                probe.publish(f'r{i}/cmd_vel', circle)
            cpu, wall = measure([proc.proc.pid], diags, window)
            out = summary(diags.by_topic['diagnostics'], rate)
    finally:
        os.unlink(path)
    out.update(cpu_figures(cpu, wall, rate))
    return out


def main() -> None:
    """Parse the options, run each size with and without the world, print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--sizes', default='10', help='robot counts, comma-separated')
    parser.add_argument('--rate', type=float, default=50.0, help='tick rate [Hz]')
    parser.add_argument('--scan-rate', type=float, default=10.0, help='scans per second')
    parser.add_argument('--window', type=float, default=5.0, help='seconds measured')
    args = parser.parse_args()
    rows = []
    for n in [int(s) for s in args.sizes.split(',')]:
        for world in (False, True):
            r = bench(n, args.rate, args.scan_rate, args.window, world)
            rows.append([n, 'map, scans, collisions' if world else 'floor: no world',
                         f'{100 * r["hz"] / args.rate:.1f} %', f'{r["jit_p99"]:.2f}',
                         f'{r["step"]:.3f}', f'{r["publish"]:.3f}',
                         f'{r["cpu_tick_us"]:.0f}'])
    table(f'fleet in a world at {args.rate:g} Hz, scans at {args.scan_rate:g} Hz (360 beams) '
          f'(load average {os.getloadavg()[0]:.1f})',
          ['N', 'world', 'ticks held', 'jitter p99 [ms]', 'stepping p50 [ms]',
           'publishing p50 [ms]', 'CPU/tick [us]'], rows)


if __name__ == '__main__':
    main()
