"""
``regress``: replay a bag offline and check it reproduces the recorded odometry.

    regress BAG [--params-file config/diff_drive.yaml] [--command cmd_vel]

Prints max and RMS position error and max heading error, with where along the run they
occur; exit 0 within tolerance, 1 outside, 2 on a bad bag or bad parameters (or fewer than
two ticks to compare). Tolerances: 1e-9 m / rad replaying ``cmd_vel_applied``; for raw
commands the one-step quantisation bound of doc/bags.md, and for ``--odometry-only`` (the
odometry's own twist through the model, any recording with odometry) its one-interval bound,
each computed per bag from the changes and the recorded spacing, unless given.
"""

from __future__ import annotations

import argparse
import sys

from robodyn_ros.bag.compare import compare
from robodyn_ros.cli.common import (
    add_replay_arguments, describe, EXIT_FAIL, EXIT_OK, run_main, run_replay)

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
        result = run_replay(args, label=PROG)
        comparison = compare(result, tolerance_position=args.tolerance_position,
                             tolerance_heading=args.tolerance_heading)
        print(f'{args.bag}: {result.recording.command_topic} through {result.spec.model} '
              f'({result.spec.method}) at {1.0 / result.dt:g} Hz, start from {result.start}, '
              f'parameters from {args.params_source}')
        for line in describe(result):
            print(line)
        print(result.events_line())
        for line in comparison.lines():
            print(line)
        return EXIT_OK if comparison.passed else EXIT_FAIL

    return run_main(PROG, body)


if __name__ == '__main__':
    sys.exit(main())
