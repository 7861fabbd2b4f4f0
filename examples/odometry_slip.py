"""
Slip in a recorded trajectory: the core's detect_slip on a bag's odometry.

Reads the odometry poses of a bag (robodyn_ros.bag, at their header stamps) and prints the
lateral (body v_y) velocity of the constant twist between consecutive poses, with the
intervals where it exceeds a threshold. A robot that rolls without slipping reads zero at any
rate (the node's own recordings read about 1e-14 m/s); process noise or a push shows up as
lateral speed, about std / sqrt(dt) for a noise of std [m / sqrt(s)] per axis.

Run: ``python examples/odometry_slip.py test/data/unicycle_limits --out /tmp/figures``
"""

import sys

from common import annotate, parse_args, plt, print_table, save
import numpy as np
from robodyn_ros.bag.errors import BagError, one_line
from robodyn_ros.bag.reader import BagReader
from robodyn_ros.bag.recording import load_odometry
from robodyn_ros.core import CoreError, detect_slip


def add_arguments(parser):
    """Add the bag, topic and threshold options."""
    parser.add_argument('bag', help='bag directory or .mcap / .db3 file')
    parser.add_argument('--odom-topic', default='odom', help='odometry topic (default: odom)')
    parser.add_argument('--threshold', type=float, default=0.01,
                        help='|v_y| [m/s] above which an interval is slip (default: 0.01)')


def main(argv=None):
    """Print the lateral-speed summary and the slipping intervals of a bag's odometry."""
    args = parse_args(__doc__, argv, add_arguments)
    try:
        with BagReader(args.bag) as reader:
            rec = load_odometry(reader, odom_topic=args.odom_topic)
        t = (rec.odom_ns - rec.odom_ns[0]) * 1e-9  # [s] from the first message
        report = detect_slip(t, rec.odom_pose, threshold=args.threshold)
    except (BagError, CoreError, OSError) as exc:
        print(f'odometry_slip: {one_line(exc)}', file=sys.stderr)
        return 1
    speed = np.abs(report.lateral_speed)
    numbers = {'messages': int(t.size), 'max_lateral_speed': report.max_lateral_speed,
               'rms_lateral_speed': float(np.sqrt(np.mean(report.lateral_speed ** 2))),
               'median_dt': float(np.median(np.diff(t))), 'threshold': args.threshold,
               'slipping_intervals': int(report.slipping.sum()),
               'runs': report.intervals}
    print_table(f'{args.bag}: {rec.odom_topic}, {t.size} poses over {t[-1]:.2f} s',
                ['max |v_y| [m/s]', 'rms v_y [m/s]', f'intervals > {args.threshold:g} m/s',
                 'runs'],
                [[f'{numbers["max_lateral_speed"]:.3e}', f'{numbers["rms_lateral_speed"]:.3e}',
                  numbers['slipping_intervals'], len(report.intervals)]])
    if report.intervals:
        print_table('slipping runs (first 10)', ['from [s]', 'to [s]', 'peak |v_y| [m/s]'],
                    [[f'{a:.3f}', f'{b:.3f}', f'{c:.4f}'] for a, b, c in report.intervals[:10]])
    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.plot(t[:-1], speed, 'k-', lw=0.8)
    ax.axhline(args.threshold, color='C3', ls=':', label='threshold')
    annotate(ax, xlabel='t [s]', ylabel='|v_y| [m/s]', title=f'lateral speed in {rec.odom_topic}')
    save(args, 'odometry_slip', fig, numbers)
    return 0


if __name__ == '__main__':
    sys.exit(main())
