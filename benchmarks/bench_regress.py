"""
Judge a seeded corpus with regress: faulty bags caught, clean ones passed, time for long bags.

    python benchmarks/bench_regress.py corpus [--seeds 20] [DIR]
    python benchmarks/bench_regress.py long [--bags 100] [--minutes 10] [DIR]

The bags are test/test_bag_verdict.py's (closed-form odometries, faults applied to the
messages); each category is one ``regress`` run over its folder, its table counted.
"""

import argparse
from pathlib import Path
import random
import shutil
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / 'test'))
from robodyn_ros.bag.synthetic import write_bag  # noqa: E402
from test_bag_verdict import gapped, jumped, odometry, RADIUS, scaled  # noqa: E402

ODOMETRY_ONLY = ['--odometry-only']
WHEELS = ['--command', 'wheel_speeds']
CATEGORIES = {  # name: (clean?, options, the bag's rows from (seed, rows, commands))
    'clean, any rule, jitter': (True, ODOMETRY_ONLY, None),
    'clean, a 1.5 s gap': (True, ODOMETRY_ONLY, lambda s, r: gapped(r, len(r) // 3, 1.5)),
    'clean wheel speeds': (True, WHEELS, lambda s, r: r),
    'twist x1.02': (False, ODOMETRY_ONLY, lambda s, r: scaled(r, 1.02)),
    'twist x1.05': (False, ODOMETRY_ONLY, lambda s, r: scaled(r, 1.05)),
    'twist x0.97': (False, ODOMETRY_ONLY, lambda s, r: scaled(r, 0.97)),
    'jump 0.2 m': (False, ODOMETRY_ONLY, lambda s, r: jumped(r, random.Random(s).randrange(
        50, len(r) - 50))),
    'gap 2.5 s': (False, ODOMETRY_ONLY, lambda s, r: gapped(r, len(r) // 2, 2.5)),
    'wheel radius +2 %': (False, WHEELS, None),
}


def regress(folder, options):
    """Run regress over a folder; return (seconds, exit code, passed, failed)."""
    start = time.perf_counter()
    run = subprocess.run([sys.executable, '-m', 'robodyn_ros.cli.regress', str(folder),
                          *options], capture_output=True, text=True)
    seconds = time.perf_counter() - start
    last = [line for line in run.stdout.splitlines() if 'verdict(s):' in line][-1]
    words = last.split()
    return seconds, run.returncode, int(words[4]), int(words[6])


def corpus(root, seeds):
    """Write and judge every category over ``seeds`` seeds; print the table."""
    print('| category | bags | passed | failed | share as expected |')
    print('|---|---|---|---|---|')
    totals = {True: [0, 0], False: [0, 0]}
    for name, (clean, options, fault) in CATEGORIES.items():
        folder = root / name.replace(' ', '_').replace(',', '').replace('%', 'pc')
        for seed in range(seeds):
            rng = random.Random(seed)
            rule = rng.choice(['start', 'end', 'mean']) if fault is None and clean else 'end'
            radius = RADIUS * 1.02 if name.startswith('wheel radius') else RADIUS
            rows, commands = odometry(seed, rule, jitter=0.0 if options is WHEELS else 0.2,
                                      radius=radius)
            rows = fault(seed, rows) if fault else rows
            write_bag(folder / f'b{seed:03d}', odom=rows,
                      wheel_speeds=commands if options is WHEELS else ())
        _, _, passed, failed = regress(folder, ['-p', 'model:=diff_drive', *options])
        right = passed if clean else failed
        totals[clean][0] += right
        totals[clean][1] += seeds
        print(f'| {name} | {seeds} | {passed} | {failed} | {right / seeds:.0%} |')
    for clean, label in ((False, 'faulty bags caught'), (True, 'clean bags passed')):
        right, count = totals[clean]
        print(f'{label}: {right} / {count} = {right / count:.1%}')


def long_bags(root, bags, minutes, distinct=10):
    """Write ``bags`` bags of ``minutes`` minutes at 50 Hz; time one regress over them."""
    for seed in range(bags):
        if seed < distinct:  # then copies of those (a bag is judged the same either way)
            rows, _ = odometry(seed, 'end', seconds=60.0 * minutes, jitter=0.2)
            write_bag(root / f'long{seed:03d}', odom=rows)
        else:
            shutil.copytree(root / f'long{seed % distinct:03d}', root / f'long{seed:03d}')
    seconds, code, passed, failed = regress(root, ODOMETRY_ONLY)
    print(f'{bags} bags of {minutes} min at 50 Hz ({len(rows)} odometry messages each): '
          f'regress --odometry-only in {seconds:.1f} s ({seconds / bags:.2f} s per bag), '
          f'exit {code}, {passed} passed, {failed} failed')


def main():
    """Entry point."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('what', choices=('corpus', 'long'))
    parser.add_argument('dir', nargs='?')
    parser.add_argument('--seeds', type=int, default=20)
    parser.add_argument('--bags', type=int, default=100)
    parser.add_argument('--minutes', type=float, default=10.0)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        root = Path(args.dir or scratch)
        if args.what == 'corpus':
            corpus(root, args.seeds)
        else:
            long_bags(root, args.bags, args.minutes)


if __name__ == '__main__':
    main()
