"""
Stop signals at any moment (issue 9): trials and clean exits per case, per executable.

    ./robodyn bench bench_signals [--exe sim_node,drive,record] [--trials 20]
                                  [--gaps 0,10,50,100,150,300] [--delays 0,50,100,200,400,700,1000]
                                  [--exec-delays 0,20,50,100] [--exe-dir DIR | --robodyn]

Three kinds of case, each run ``--trials`` times per executable, every process on its own
domain-isolated ROS_DOMAIN_ID:

- pair, gap G ms: once the process printed its running line, a stop signal, then a second one
  G ms later (the ordered pairs of SIGINT / SIGTERM / SIGHUP in turn);
- single, delay D ms: one stop signal D ms after the process blocked the stop signals (main()'s
  first statement in the console script's entry function; then come the imports, rclpy's
  start, the node's construction), SIGINT / SIGTERM / SIGHUP in turn;
- exec, delay D ms: the same D ms after ``Popen`` returned (the process exists). A signal
  before main() blocked them meets Python's defaults (SIGINT: KeyboardInterrupt, SIGTERM /
  SIGHUP: killed); the "in main" column counts the trials whose signal came after the block.

A trial is clean when the exit code is 0, no traceback was printed and (record) the bag opens;
one whose signal came before main() when the process ended with no traceback through
robodyn_ros code (test/signal_trials.py).
``--exe-dir`` runs another checkout's executables (e.g. ``/work/main/.venv/lib/robodyn_ros``, or
a colcon workspace's ``install/robodyn_ros/lib/robodyn_ros`` with its setup.bash sourced) for a
before / after comparison; ``--robodyn`` starts them as ``./robodyn run EXE`` (the PyPI route's
own entry point, its set-up check included). Prints a table; asserts nothing.
"""

from __future__ import annotations

import argparse
import collections
import itertools
import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent / 'test'))
import rosproc  # noqa: E402, I100
from signal_trials import run_trial, signal_pairs, SIGNALS  # noqa: E402

ROBODYN = pathlib.Path(__file__).resolve().parent.parent / 'robodyn'


def _floats(text: str) -> list[float]:
    return [float(v) for v in text.split(',') if v]


def main() -> None:
    """Run the trials and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--exe', default='sim_node,drive,record')
    parser.add_argument('--trials', type=int, default=20)
    parser.add_argument('--gaps', type=_floats, default=[0, 10, 50, 100, 150, 300])
    parser.add_argument('--delays', type=_floats, default=[0, 50, 100, 200, 400, 700, 1000])
    parser.add_argument('--exec-delays', type=_floats, default=[0, 20, 50, 100, 150])
    route = parser.add_mutually_exclusive_group()
    route.add_argument('--exe-dir', default=None)
    route.add_argument('--robodyn', action='store_true')
    opts = parser.parse_args()
    print(f'{"exe":9s} {"case":18s} {"trials":>6s} {"in main":>7s} {"clean":>6s}  '
          'not clean (count x outcome)')
    with rosproc.allocate_domain() as lease:
        for exe in opts.exe.split(','):
            cases = [('pair', g) for g in opts.gaps] + [('single', d) for d in opts.delays] \
                + [('exec', d) for d in opts.exec_delays]
            origins = {'pair': 'ready', 'single': 'blocked', 'exec': 'exec'}
            for kind, ms in cases:
                sigs = signal_pairs() if kind == 'pair' else \
                    ((s,) for s in itertools.cycle(SIGNALS))
                bad: collections.Counter[str] = collections.Counter()
                clean = started = 0
                for _, signals in zip(range(opts.trials), sigs):
                    out = run_trial(exe, lease.domain_id, signals, origin=origins[kind],
                                    delay=0.0 if kind == 'pair' else ms * 1e-3,
                                    gap=ms * 1e-3, exe_dir=opts.exe_dir,
                                    command=[str(ROBODYN), 'run', exe] if opts.robodyn else None)
                    started += out.in_main
                    if out.clean:
                        clean += 1
                    else:
                        bad[out.describe().split(': ', 1)[1]] += 1
                label = f'{kind} {"gap" if kind == "pair" else "at"} {ms:g} ms'
                detail = '; '.join(f'{n} x {what}' for what, n in bad.most_common())
                print(f'{exe:9s} {label:18s} {opts.trials:6d} {started:7d} {clean:6d}  '
                      f'{detail}', flush=True)


if __name__ == '__main__':
    main()
