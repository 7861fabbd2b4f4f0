"""
``regress``: replay a bag offline and check it reproduces the recorded odometry.

    regress BAG [--params-file config/diff_drive.yaml] [--command cmd_vel]

Prints max and RMS position error and max heading error, with where along the run they
occur; exit 0 within tolerance, 1 outside, 2 on a bad bag or bad parameters (or fewer than
two ticks to compare). Tolerances: 1e-9 m / rad replaying ``cmd_vel_applied``; for raw
commands the one-step quantisation bound of doc/bags.md, and for ``--odometry-only`` (the
odometry's own twist through the model, any recording with odometry) its one-interval bound,
each computed per bag from the changes and the recorded spacing, unless given.

A fleet bag (a node's ``robots``): every robot (or those chosen with ``--robot NAME``) is
replayed through its own namespace and parameters and reported on its own; exit 1 if any
robot fails.

``--drift`` replays nothing: it measures the recorded odometry against the recorded
``ground_truth`` of the same run (the encoder-noise drift, ``bag.drift``): position, yaw and
travelled-distance drift over time and their random-walk rates; exit 1 only when a given
``--tolerance-position`` / ``--tolerance-heading`` is exceeded.
"""

from __future__ import annotations

import argparse
import sys

from robodyn_ros.bag.compare import compare
from robodyn_ros.bag.drift import GROUND_TRUTH_TOPIC, load_drift
from robodyn_ros.bag.reader import BagReader
from robodyn_ros.cli.common import (
    add_replay_arguments, CliError, describe, EXIT_FAIL, EXIT_OK, fleet_summary, run_main,
    run_replays)

PROG = 'regress'


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser."""
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.split('\n\n')[0].strip())
    add_replay_arguments(parser)
    parser.add_argument('--tolerance-position', type=float, metavar='M',
                        help='position tolerance [m] (default: see above)')
    parser.add_argument('--tolerance-heading', type=float, metavar='RAD',
                        help='heading tolerance [rad] (default: see above)')
    parser.add_argument('--drift', action='store_true',
                        help='compare the recorded odometry (--odom) with the recorded ground '
                             'truth instead of replaying: its drift over time')
    parser.add_argument('--ground-truth', default=GROUND_TRUTH_TOPIC, metavar='TOPIC',
                        help=f'the true state for --drift (default: {GROUND_TRUTH_TOPIC})')
    return parser


def drift_report(args: argparse.Namespace) -> int:
    """Print the odometry's drift from the ground truth; exit 1 past a given tolerance."""
    if args.command or args.odometry_only:
        raise CliError('--drift replays nothing; drop --command / --odometry-only')
    robots = getattr(args, 'robots', None) or []
    if len(robots) > 1:
        raise CliError('--drift measures one robot; give one --robot NAME')
    with BagReader(args.bag) as reader:
        drift = load_drift(reader, truth_topic=args.ground_truth, odom_topic=args.odom,
                           robot=robots[0] if robots else '')
    print(f'{args.bag}: ' + '\n'.join(drift.lines()))
    if args.tolerance_position is None and args.tolerance_heading is None:
        return EXIT_OK
    failed = drift.exceeds(args.tolerance_position, args.tolerance_heading)
    limits = ((args.tolerance_position, 'm'), (args.tolerance_heading, 'rad'))
    given = [f'{value:.3e} {unit}' for value, unit in limits if value is not None]
    print(f'tolerance: {", ".join(given)} (given)\nresult: {"FAIL" if failed else "PASS"}')
    return EXIT_FAIL if failed else EXIT_OK


def main(argv: list[str] | None = None) -> int:
    """Entry point."""
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)

    def body() -> int:
        if args.drift:
            return drift_report(args)
        runs = run_replays(args, label=PROG)
        comparisons = []
        for run in runs:
            result = run.result
            comparison = compare(result, tolerance_position=args.tolerance_position,
                                 tolerance_heading=args.tolerance_heading)
            if run.robot:
                print(f'== robot {run.robot}: {comparison.verdict}')
            where = f'{args.bag} robot {run.robot}' if run.robot else f'{args.bag}'
            print(f'{where}: {result.recording.command_topic} through '
                  f'{result.spec.model} ({result.spec.method}) at {1.0 / result.dt:g} Hz, '
                  f'start from {result.start}, parameters from {args.params_source}')
            for line in describe(result):
                print(line)
            print(result.events_line())
            if result.collisions_line() is not None:
                print(result.collisions_line())
            for line in comparison.lines():
                print(line)
            comparisons.append(comparison)
        if runs[0].robot:
            for line in fleet_summary(runs, comparisons):
                print(line)
        return EXIT_OK if all(c.passed for c in comparisons) else EXIT_FAIL

    return run_main(PROG, body)


if __name__ == '__main__':
    sys.exit(main())
