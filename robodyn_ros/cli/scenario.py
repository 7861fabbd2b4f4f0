"""
``scenario FILE...``: run scenario files, print each one's criteria table, write JUnit XML.

Exit code 0 when every check of every scenario passed, 1 when one failed, 2 for a file that
cannot be run (doc/scenarios.md).
"""

from __future__ import annotations

import argparse
import pathlib
import signal
import sys
from typing import Sequence
from xml.etree import ElementTree

from robodyn_ros.cli.common import EXIT_ERROR, EXIT_FAIL, EXIT_OK, fail, run_main
from robodyn_ros.node.cmdline import split_ros_args
from robodyn_ros.testing import scenario as scenarios


def build_parser() -> argparse.ArgumentParser:
    """Return the command line's parser."""
    parser = argparse.ArgumentParser(
        prog='scenario', description='Run scenario files: a table of criteria each, JUnit XML, '
        'exit 1 when a check fails.')
    parser.add_argument('files', nargs='+', type=pathlib.Path, metavar='FILE',
                        help='scenario YAML files')
    parser.add_argument('--junit', type=pathlib.Path, metavar='PATH',
                        help='write the results as JUnit XML (one testcase per check)')
    parser.add_argument('--bags', type=pathlib.Path, metavar='DIR',
                        help='write each run as a bag DIR/<file stem>')
    parser.add_argument('--domain-id', type=int, metavar='N',
                        help='ROS domain of the runs (default: a free one in 1..100)')
    return parser


def table(outcome: scenarios.Outcome) -> list[str]:
    """Return the criteria table of a run, one line per check."""
    rows = [('criterion', 'robot', 'measured', 'limit', 'result')] + [
        (c.criterion, c.robot or '-', c.measured, c.limit, 'PASS' if c.passed else 'FAIL')
        for c in outcome.checks]
    widths = [max(len(r[i]) for r in rows) for i in range(5)]
    lines = [f'{outcome.scenario.name}: {outcome.mode}, {outcome.sim_time:.2f} s simulated in '
             f'{outcome.wall_time:.2f} s']
    lines += ['  ' + '  '.join(v.ljust(w) for v, w in zip(row, widths)).rstrip() for row in rows]
    lines += [f'    {c.criterion}: {c.detail}' for c in outcome.checks if c.detail]
    lines += [f'  metrics{f" {name!r}" if name else ""}: ' +
              ', '.join(f'{key} {value:.3f}' for key, value in values.items())
              for name, values in outcome.metrics.items()]
    lines.append(f'  result: {"PASS" if outcome.passed else "FAIL"}')
    return lines


def junit(outcomes: Sequence[scenarios.Outcome]) -> ElementTree.ElementTree:
    """Return the JUnit XML of runs: a testsuite per scenario, a testcase per check."""
    root = ElementTree.Element('testsuites')
    for outcome in outcomes:
        failed = sum(not c.passed for c in outcome.checks)
        suite = ElementTree.SubElement(
            root, 'testsuite', name=outcome.scenario.name, tests=str(len(outcome.checks)),
            failures=str(failed), errors='0', time=f'{outcome.wall_time:.3f}')
        properties = ElementTree.SubElement(suite, 'properties')
        ElementTree.SubElement(properties, 'property', name='mode', value=outcome.mode)
        for robot, values in outcome.metrics.items():
            for key, value in values.items():
                ElementTree.SubElement(properties, 'property', value=f'{value:.6g}',
                                       name=f'{robot}.{key}' if robot else key)
        for check in outcome.checks:
            name = f'{check.criterion}[{check.robot}]' if check.robot else check.criterion
            case = ElementTree.SubElement(suite, 'testcase', name=name,
                                          classname=outcome.scenario.name)
            if not check.passed:
                text = f'measured {check.measured}, limit {check.limit}'
                ElementTree.SubElement(case, 'failure', message=text).text = \
                    f'{text}\n{check.detail}'.strip()
    return ElementTree.ElementTree(root)


def main(argv: list[str] | None = None) -> int:
    """Run the scenarios given on the command line."""
    own, _ = split_ros_args(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(own)
    signal.signal(signal.SIGTERM, signal.default_int_handler)  # stop the runs' processes too

    def body() -> int:
        try:
            loaded = [scenarios.load(path) for path in args.files]
        except scenarios.ScenarioError as exc:
            fail('scenario', str(exc), EXIT_ERROR)
        outcomes = []
        for path, item in zip(args.files, loaded):
            bag = args.bags / path.stem if args.bags else None
            outcomes.append(scenarios.run(item, bag=bag, domain_id=args.domain_id))
            print('\n'.join(table(outcomes[-1])), flush=True)
        if args.junit:
            tree = junit(outcomes)
            ElementTree.indent(tree)
            tree.write(args.junit, encoding='utf-8', xml_declaration=True)
        return EXIT_OK if all(o.passed for o in outcomes) else EXIT_FAIL
    return run_main('scenario', body)


if __name__ == '__main__':
    sys.exit(main())
