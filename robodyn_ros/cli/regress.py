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
"""

from __future__ import annotations

import argparse
import sys

from robodyn_ros.bag.compare import compare
from robodyn_ros.cli.common import (
    add_replay_arguments, describe, EXIT_FAIL, EXIT_OK, fleet_summary, run_main, run_replays)

PROG = 'regress'


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser."""
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.split('\n\n')[0].strip())
    add_replay_arguments(parser)
    parser.add_argument('--tolerance-position', type=float, metavar='M',
                        help='position tolerance [m] (default: see above)')
    parser.add_argument('--tolerance-heading', type=float, metavar='RAD',
                        help='heading tolerance [rad] (default: see above)')
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point."""
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)

    def body() -> int:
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
