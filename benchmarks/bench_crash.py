"""
Crash-safety benchmarks: data lost when ``record`` is killed, and ``recover``'s speed.

    ./robodyn bench bench_crash [--trials 20] [--duration 30] [--rate 50] [--storage mcap]

1. SIGKILL at random moments: for each trial the installed ``record`` (separate process, own
   ROS domain) records nav_msgs/Odometry published here at ``--rate``; it is killed with
   SIGKILL at a moment drawn uniformly from the ``--duration`` s recording (seeded), then
   ``recover`` rebuilds the bag. Seconds lost = the kill time minus the send time of the last
   message recovered (every earlier one is checked present, in order). Floor: the writer's
   flush interval (data younger than it may be in memory when the kill comes).
2. ``recover`` of a 10-minute 50 Hz bag (synthetic: odom, cmd_vel_applied at 50 Hz, cmd_vel at
   20 Hz) cut 1 % before its end (inside its last chunk), against the floor of reading the
   same complete bag's messages with the reader (and a byte copy of the file).
"""

from __future__ import annotations

import argparse
import importlib
import os
from pathlib import Path
import random
import shutil
import statistics
import sys
import tempfile
import time

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / 'test'))
sys.path.insert(0, str(REPO / 'benchmarks'))

from robodyn_ros.bag.plugins import FLUSH_INTERVAL  # noqa: E402
from robodyn_ros.bag.reader import BagReader  # noqa: E402
from robodyn_ros.bag.recover import recover  # noqa: E402


def bench_kills(tmp: Path, trials: int, duration: float, rate: float, storage: str,
                seed: int) -> list[str]:
    """Return one row per SIGKILL trial and a summary line."""
    rosproc = importlib.import_module('rosproc')
    from nav_msgs.msg import Odometry
    rng = random.Random(seed)
    rows = ['| trial | killed at [s] | sent | recovered | lost [s] |', '|---|---|---|---|---|']
    losses = []
    unmatched = 0
    with rosproc.allocate_domain() as lease, rosproc.Probe(lease.domain_id) as probe:
        pub = probe.publisher('/odom', Odometry, rosproc.COLLECT)
        msg = Odometry()
        msg.header.frame_id = 'odom'
        for trial in range(trials):
            kill_at = rng.uniform(0.0, duration)
            bag = tmp / f'kill_{trial}'
            rec = rosproc.RosProcess(lease.domain_id, rosproc.exe_path('record'),
                                     args=['-o', str(bag), '-s', storage, 'odom',
                                           '--type', 'odom:=nav_msgs/msg/Odometry'])
            with rec:
                rec.wait_for_output('recording')
                probe.wait_until(lambda: pub.get_subscription_count() > 0, 30.0, 'recorder')
                sent: list[float] = []
                start = time.monotonic()
                while time.monotonic() - start < kill_at:
                    msg.pose.pose.position.x = float(len(sent))
                    pub.publish(msg)
                    sent.append(time.monotonic())
                    probe.spin_for(max(0.0, start + len(sent) / rate - time.monotonic()))
                rec.proc.kill()
                killed = time.monotonic()
                rec.wait(10.0)
            got = 0
            try:
                result = recover(bag, tmp / f'kill_{trial}_recovered')
                with BagReader(result.output) as reader:
                    xs = [reader.decode('nav_msgs/msg/Odometry', d).pose.pose.position.x
                          for _, _, d in reader.messages(['/odom'])]
                first = int(xs[0]) if xs else 0  # sent before the reader matched: not a loss
                if xs != [float(first + i) for i in range(len(xs))]:
                    raise RuntimeError(f'recovered messages out of order or changed: '
                                       f'{xs[:5]} ... {xs[-5:]}')
                got = first + len(xs)
                unmatched += first
            except Exception as err:  # noqa: B902 - an empty bag (killed at once) recovers none
                print(f'trial {trial}: {err}', file=sys.stderr)
            lost = killed - (sent[got - 1] if got else start) if got < len(sent) else 0.0
            losses.append(lost)
            rows.append(f'| {trial} | {kill_at:.2f} | {len(sent)} | {got} | {lost:.3f} |')
            shutil.rmtree(bag, ignore_errors=True)
    rows.append('')
    rows.append(f'lost: max {max(losses):.3f} s, mean {statistics.mean(losses):.3f} s over '
                f'{trials} kills of a {duration:g} s {rate:g} Hz {storage} recording '
                f'(floor: flush interval {FLUSH_INTERVAL:g} s; target <= 1 s); {unmatched} '
                'message(s) sent before the recorder had matched the publisher, not counted')
    return rows


def bench_recover(tmp: Path, minutes: float, storage: str) -> list[str]:
    """Return recover's time on a long bag cut inside its last chunk, beside the floors."""
    bench_bag = importlib.import_module('bench_bag')
    bag = tmp / 'long'
    ticks = bench_bag.make_long_bag(bag, minutes, storage=storage)
    file = next(p for p in bag.iterdir() if p.suffix in ('.mcap', '.db3'))
    start = time.perf_counter()
    with BagReader(bag) as reader:
        count = sum(1 for _ in reader.messages(list(reader.topics)))
    read = time.perf_counter() - start
    start = time.perf_counter()
    shutil.copy(file, tmp / 'copy')
    copy = time.perf_counter() - start
    cut = tmp / 'cut'
    cut.mkdir()
    size = file.stat().st_size
    with file.open('rb') as source, (cut / file.name).open('wb') as sink:
        sink.write(source.read(size - size // 100 if storage == 'mcap' else size))
    start = time.perf_counter()
    result = recover(cut, tmp / 'cut_recovered')
    elapsed = time.perf_counter() - start
    return [
        '| step | wall [s] | messages |', '|---|---|---|',
        f'| recover, {minutes:g} min 50 Hz {storage} bag ({ticks} ticks, {size / 2**20:.1f} MiB)'
        f' cut 1 % before its end (inside its last chunk) | {elapsed:.3f} | {result.messages} |',
        f'| floor: read every message of the complete bag | {read:.3f} | {count} |',
        f'| floor: byte copy of the storage file | {copy:.3f} | |',
    ]


def main() -> int:
    """Run both benchmarks and print markdown tables."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--trials', type=int, default=20)
    parser.add_argument('--duration', type=float, default=30.0, help='[s] recording length')
    parser.add_argument('--rate', type=float, default=50.0, help='[Hz] odometry rate')
    parser.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap')
    parser.add_argument('--minutes', type=float, default=10.0, help='recover benchmark bag')
    parser.add_argument('--seed', type=int, default=1)
    parser.add_argument('--skip-kills', action='store_true')
    args = parser.parse_args()
    print(f'# bench_crash ({os.cpu_count()} cores, python {sys.version.split()[0]})\n')
    with tempfile.TemporaryDirectory(prefix='robodyn-bench-') as name:
        tmp = Path(name)
        print('## recover\n')
        print('\n'.join(bench_recover(tmp, args.minutes, args.storage)) + '\n')
        if not args.skip_kills:
            print('## SIGKILL of record at random moments\n')
            print('\n'.join(bench_kills(tmp, args.trials, args.duration, args.rate,
                                        args.storage, args.seed)) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
