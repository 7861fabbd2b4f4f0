"""
Time ``record``'s stop after SIGINT / SIGTERM / SIGHUP beside a 50 Hz sim_node.

From the signal to its exit, and the odometry ticks missing between the first recorded one
and the signal (every tick received before the signal must be there).

    ./robodyn bench bench_record_stop [--trials 5] [--domain 140]
"""

import argparse
from pathlib import Path
import signal
import statistics
import sys
import tempfile
import time

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / 'test'))
from robodyn_ros.bag import BagReader  # noqa: E402
from rosproc import exe_path, RosProcess  # noqa: E402

PERIOD_NS = 20_000_000  # sim_node's 50 Hz


def trial(domain, sig, folder):
    """Record 3 s of a running sim_node, signal; return (seconds to exit, missing, after)."""
    bag = folder / f'b{time.monotonic_ns()}'
    with RosProcess(domain, exe_path('sim_node')) as node:
        node.wait_for_output('at 50 Hz')
        with RosProcess(domain, exe_path('record'), args=['-o', str(bag), 'odom']) as rec:
            rec.wait_for_output('recording')
            time.sleep(5.0)  # the recorder learns /odom from the graph first
            sent = time.time_ns()
            rec.proc.send_signal(sig)
            code = rec.proc.wait(timeout=30.0)
            seconds = (time.time_ns() - sent) * 1e-9
            assert code == 0, rec.output()
    with BagReader(bag) as reader:
        rows = [(receive, reader.decode('nav_msgs/msg/Odometry', data).header.stamp)
                for _, receive, data in reader.messages(['/odom'])]
    stamps = [s.sec * 1_000_000_000 + s.nanosec for _, s in rows]
    before = [s for s in stamps if s <= sent - PERIOD_NS]  # published a period before
    if not before:
        return seconds, None, 0  # nothing recorded yet (no match in 5 s)
    expected = (before[-1] - before[0]) // PERIOD_NS + 1
    late = sum(receive > sent for receive, _ in rows)
    return seconds, expected - len(set(before)), late


def main():
    """Entry point."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--trials', type=int, default=5)
    parser.add_argument('--domain', type=int, default=140)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
            runs = [trial(args.domain, sig, Path(scratch)) for _ in range(args.trials)]
            stops = [r[0] for r in runs]
            print(f'{sig.name}: exit after the signal in {min(stops):.3f} / '
                  f'{statistics.median(stops):.3f} / {max(stops):.3f} s (min / median / max of '
                  f'{len(runs)}); odometry ticks missing before it: {[r[1] for r in runs]}; '
                  f'received after it and kept: {[r[2] for r in runs]}')


if __name__ == '__main__':
    main()
