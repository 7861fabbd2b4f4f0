"""
Bag benchmarks: replay speed, recorder throughput, bag size per minute.

    ./robodyn bench bench_bag [--quick]

1. Replay speed, in simulated seconds per wall second, on a synthetic 10-minute 50 Hz bag
   (diff_drive, odom + cmd_vel_applied at 50 Hz, cmd_vel at 20 Hz), for both command topics,
   with and without writing the replayed odom and pose to a new bag; then K such recordings
   replayed as K rows of one batch (``bag.replay.replay_many``), the aggregate speed beside
   the floor in the same run: the bare batched exact integration of K rows over the same
   steps (the model's closed form ``Model.exact``: no rule, no command, no bookkeeping).
2. Recorder throughput: the installed ``record`` (separate process, own ROS domain) against
   an rclpy publisher of nav_msgs/Odometry paced at increasing rates (reliable, depth 1000 on
   both sides) for a few seconds each; the highest rate with no message lost.
3. Bag size per minute at 50 Hz per storage (and with --compress), for the robot's default
   topics and for odom alone.
"""

from __future__ import annotations

import argparse
import importlib
import math
import os
from pathlib import Path
import signal
import sys
import tempfile
import time

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / 'test'))

from robodyn_ros.bag.compare import compare  # noqa: E402
from robodyn_ros.bag.output import write_replay  # noqa: E402
from robodyn_ros.bag.reader import BagReader  # noqa: E402
from robodyn_ros.bag.recording import load_recording  # noqa: E402
from robodyn_ros.bag.replay import Member, replay, replay_many  # noqa: E402
from robodyn_ros.bag.synthetic import odometry_message, twist_message  # noqa: E402
from robodyn_ros.bag.typestore import message_class, serialize  # noqa: E402
from robodyn_ros.bag.writer import BagWriter  # noqa: E402
from robodyn_ros.core import body_velocity, RobotSpec, Simulator, twist_to_input  # noqa: E402
from robodyn_ros.core.models import get_model  # noqa: E402

RATE = 50.0  # [Hz]
T0 = 1_700_000_000_000_000_000  # [ns]


def _dir_size(path: Path) -> int:
    return sum(f.stat().st_size for f in path.rglob('*') if f.is_file())


def make_long_bag(path: Path, minutes: float, *, storage: str = 'mcap',
                  compress: bool = False, extra_topics: bool = False) -> int:
    """Write a diff_drive run as sim_node would publish it; return the tick count."""
    dt = 1.0 / RATE
    dt_ns = int(round(dt * 1e9))
    n = int(minutes * 60 * RATE)
    p = dict(get_model('diff_drive').param_defaults)  # sim_node's default wheels
    sim = Simulator('diff_drive', 'exact', p)
    stamped = message_class('geometry_msgs/msg/TwistStamped')
    header = message_class('std_msgs/msg/Header')
    time_cls = message_class('builtin_interfaces/msg/Time')
    pose_cls = message_class('geometry_msgs/msg/PoseStamped')
    joint_cls = message_class('sensor_msgs/msg/JointState')
    with BagWriter(path, storage=storage, compress=compress) as writer:
        writer.add_topic('/cmd_vel', 'geometry_msgs/msg/Twist')
        writer.add_topic('/cmd_vel_applied', 'geometry_msgs/msg/TwistStamped')
        writer.add_topic('/odom', 'nav_msgs/msg/Odometry')
        if extra_topics:
            writer.add_topic('/pose', 'geometry_msgs/msg/PoseStamped')
            writer.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
        cmd = (0.0, 0.0)
        for k in range(1, n + 1):
            t_ns = T0 + k * dt_ns
            if k % 3 == 1 or extra_topics:  # cmd_vel at ~17 Hz (50 Hz with all topics)
                t = k * dt
                cmd = (0.15 + 0.05 * math.sin(0.1 * t), 0.8 * math.sin(0.05 * t))
                writer.write('/cmd_vel', t_ns - dt_ns // 3, serialize(
                    twist_message(*cmd), 'geometry_msgs/msg/Twist'))
            u = twist_to_input('diff_drive', cmd[0], cmd[1], p, None, None)
            result = sim.step(u, dt)
            x = result.state
            v, _, w = body_velocity(sim.model, x, result.u_applied, p)
            sec, nsec = divmod(t_ns, 1_000_000_000)
            stamp = time_cls(sec=sec, nanosec=nsec)
            applied = twist_message(float(v), float(w), angular_x=float(u[0]),
                                    angular_y=float(u[1]))
            writer.write('/cmd_vel_applied', t_ns, serialize(
                stamped(header=header(stamp=stamp, frame_id='base_link'), twist=applied),
                'geometry_msgs/msg/TwistStamped'))
            odom = odometry_message(t_ns, x[0], x[1], x[2], float(v), float(w))
            writer.write('/odom', t_ns, serialize(odom, 'nav_msgs/msg/Odometry'))
            if extra_topics:
                writer.write('/pose', t_ns, serialize(
                    pose_cls(header=odom.header, pose=odom.pose.pose),
                    'geometry_msgs/msg/PoseStamped'))
                writer.write('/joint_states', t_ns, serialize(joint_cls(
                    header=header(stamp=stamp, frame_id=''),
                    name=['wheel_left_joint', 'wheel_right_joint'],
                    position=np.array([0.1 * k, 0.12 * k]), velocity=np.array(u[::-1]),
                    effort=np.zeros(0)), 'sensor_msgs/msg/JointState'))
    return n


def bench_replay(tmp: Path, minutes: float) -> list[str]:
    """Return the replay speed table rows."""
    bag = tmp / 'long'
    t = time.perf_counter()
    n = make_long_bag(bag, minutes)
    build = time.perf_counter() - t
    # The node's defaults (RobotSpec's timeout, the model's wheels) at the bag's rate.
    spec = RobotSpec(model='diff_drive', method='exact',
                     params=dict(get_model('diff_drive').param_defaults), publish_rate=RATE)
    rows = [f'bag: {minutes:g} min at {RATE:g} Hz = {n} ticks, {_dir_size(bag) / 1e6:.1f} MB '
            f'(built in {build:.1f} s)', '',
            '| command topic | output bag | wall [s] | simulated [s] | x real time | '
            'max error [m] |', '|---|---|---|---|---|---|']
    for command in ('/cmd_vel_applied', '/cmd_vel'):
        for output in (False, True):
            t = time.perf_counter()
            with BagReader(bag) as reader:
                rec = load_recording(reader, command_topic=command, timeout=0.5)
            result = replay(rec, spec)
            comparison = compare(result)
            if output:
                write_replay(result, tmp / f'out{command.replace("/", "_")}', overwrite=True)
            wall = time.perf_counter() - t
            simulated = len(result.t_ns) / RATE
            rows.append(f'| {command} | {"yes" if output else "no"} | {wall:.2f} | '
                        f'{simulated:.0f} | {simulated / wall:.0f} | '
                        f'{comparison.max_position_error:.1e} |')
    return rows


def bench_batch(tmp: Path, sizes: tuple[int, ...]) -> list[str]:
    """
    Return the batch table: K copies of the long bag's recording as K rows of one batch.

    Replay only: each command topic's recording is loaded once before the clock starts (a
    bag's loading is its own, not batched). Aggregate x real time = K x simulated / wall.
    """
    spec = RobotSpec(model='diff_drive', method='exact',
                     params=dict(get_model('diff_drive').param_defaults), publish_rate=RATE)
    model, p = get_model('diff_drive'), dict(get_model('diff_drive').param_defaults)
    rows = ['| command topic | K bags | wall [s] | simulated [s] | aggregate x real time | '
            'floor wall [s] | floor x real time | max error [m] |',
            '|---|---|---|---|---|---|---|---|']
    recs = {}
    for command in ('/cmd_vel_applied', '/cmd_vel'):
        with BagReader(tmp / 'long') as reader:
            recs[command] = load_recording(reader, command_topic=command, timeout=0.5)
    floors = {}
    for k in sizes:
        steps = len(recs['/cmd_vel'].odom_ns) - 1
        x, u = np.zeros((k, 3)), np.tile([6.0, 5.0], (k, 1))
        t = time.perf_counter()
        for _ in range(steps):
            x = model.exact(x, u, 1.0 / RATE, p)
        floors[k] = time.perf_counter() - t
    for command, rec in recs.items():
        for k in sizes:
            t = time.perf_counter()
            results = replay_many([Member(rec, spec)] * k)
            wall = time.perf_counter() - t
            simulated = k * len(results[0].t_ns) / RATE
            error = max(compare(r).max_position_error for r in results[:1] + results[-1:])
            rows.append(f'| {command} | {k} | {wall:.2f} | {simulated:.0f} | '
                        f'{simulated / wall:.0f} | {floors[k]:.2f} | '
                        f'{simulated / floors[k]:.0f} | {error:.1e} |')
    return rows


def bench_replay_jittered(tmp: Path, minutes: float) -> list[str]:
    """
    Return the replay-speed row of a Nav2-like bag (recorded-stamp stepping, sub-steps).

    Odometry every 36 ms +-20 % with a 2 s gap every minute, cmd_vel at 20 Hz.
    """
    import random
    rng = random.Random(5)
    bag = tmp / 'jittered'
    spec = RobotSpec(model='unicycle', cmd_vel_timeout=0.0, publish_rate=RATE)
    end = T0 + int(minutes * 60e9)
    stamps = [T0]
    while stamps[-1] < end:
        gap = (len(stamps) % 1667) == 0
        stamps.append(stamps[-1] + (2_000_000_000 if gap else
                                    int(36_000_000 * rng.uniform(0.8, 1.2))))
    odom_type = 'nav_msgs/msg/Odometry'
    twist_type = 'geometry_msgs/msg/Twist'
    with BagWriter(bag) as writer:
        writer.add_topic('/odom', odom_type)
        writer.add_topic('/cmd_vel', twist_type)
        events = [(s, '/odom', serialize(odometry_message(s, 0.0, 0.0, 0.0, 0.5, 0.2),
                                         odom_type)) for s in stamps]
        events += [(t, '/cmd_vel', serialize(twist_message(0.5, 0.2), twist_type))
                   for t in range(T0 - 1_000_000, end, 50_000_000)]
        for t, topic, data in sorted(events, key=lambda e: e[0]):
            writer.write(topic, t, data)
    start = time.perf_counter()
    with BagReader(bag) as reader:
        rec = load_recording(reader, command_topic='/cmd_vel', timeout=0.0)
    result = replay(rec, spec)
    wall = time.perf_counter() - start
    simulated = (stamps[-1] - stamps[0]) * 1e-9
    return [f'| /cmd_vel, odometry every 36 ms +-20 % with gaps ({result.spacing.steps} steps '
            f'for {len(stamps) - 1} intervals, {result.spacing.gaps} gaps) | no | {wall:.2f} | '
            f'{simulated:.0f} | {simulated / wall:.0f} | - |']


def bench_sizes(tmp: Path) -> list[str]:
    """Return the bag size per minute rows."""
    rows = ['| topics | storage | compressed | size per minute [KiB] |', '|---|---|---|---|']
    for extra, label in ((True, 'cmd_vel, cmd_vel_applied, odom, pose, joint_states'),
                         (False, 'cmd_vel (17 Hz), cmd_vel_applied, odom')):
        for storage in ('mcap', 'sqlite3'):
            for compress in (False, True):
                bag = tmp / f'size_{storage}_{compress}_{extra}'
                make_long_bag(bag, 1.0, storage=storage, compress=compress, extra_topics=extra)
                rows.append(f'| {label} | {storage} | {"zstd" if compress else "no"} | '
                            f'{_dir_size(bag) / 1024:.0f} |')
    return rows


def bench_recorder(tmp: Path, rates: list[float], seconds: float) -> list[str]:
    """Return recorder throughput rows: publish paced Odometry, count what the bag holds."""
    rosproc = importlib.import_module('rosproc')
    from nav_msgs.msg import Odometry
    from rclpy.duration import Duration
    rows = ['| target [msg/s] | published [msg/s] | recorded | lost |', '|---|---|---|---|']
    best = 0.0
    with rosproc.allocate_domain() as lease, rosproc.Probe(lease.domain_id) as probe:
        pub = probe.publisher('/odom', Odometry, rosproc.COLLECT)
        msg = Odometry()
        msg.header.frame_id = 'odom'
        msg.child_frame_id = 'base_link'
        for rate in rates:
            bag = tmp / f'rec_{int(rate)}'
            rec = rosproc.RosProcess(lease.domain_id, rosproc.exe_path('record'),
                                     args=['-o', str(bag), 'odom',
                                           '--type', 'odom:=nav_msgs/msg/Odometry'])
            with rec:
                deadline = time.monotonic() + 30
                while 'recording' not in rec.output() and time.monotonic() < deadline:
                    time.sleep(0.05)
                probe.wait_until(lambda: pub.get_subscription_count() > 0, 30.0, 'recorder')
                probe.spin_for(0.3)
                n = int(rate * seconds)
                start = time.perf_counter()
                for i in range(n):
                    target = start + i / rate
                    while time.perf_counter() < target:
                        pass
                    msg.header.stamp.sec = i
                    pub.publish(msg)
                elapsed = time.perf_counter() - start
                pub.wait_for_all_acked(Duration(seconds=10.0))
                rec.stop(signal.SIGINT, timeout=30.0)
            with BagReader(bag) as reader:
                got = reader.topics['/odom'].message_count if '/odom' in reader.topics else 0
            lost = n - got
            if lost == 0:
                best = max(best, n / elapsed)
            rows.append(f'| {rate:.0f} | {n / elapsed:.0f} | {got} | {lost} |')
    rows.append('')
    rows.append(f'highest rate without loss: {best:.0f} msg/s')
    return rows


def main() -> int:
    """Run all three benchmarks and print markdown tables."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--quick', action='store_true', help='1-minute bag, fewer rates')
    parser.add_argument('--replay-only', action='store_true', help='the replay tables only')
    args = parser.parse_args()
    load = ', '.join(f'{v:.2f}' for v in os.getloadavg())
    print(f'# bench_bag ({os.cpu_count()} cores, python {sys.version.split()[0]}, '
          f'load average {load})\n')
    with tempfile.TemporaryDirectory(prefix='robodyn-bench-') as name:
        tmp = Path(name)
        print('## Replay speed (simulated s per wall s)\n')
        print('\n'.join(bench_replay(tmp, 1.0 if args.quick else 10.0)))
        print('\n'.join(bench_replay_jittered(tmp, 1.0 if args.quick else 10.0)) + '\n')
        print('## K bags as K rows of one batch (replay only)\n')
        print('\n'.join(bench_batch(tmp, (1, 8, 64))) + '\n')
        if not args.replay_only:
            print('## Bag size per minute at 50 Hz\n')
            print('\n'.join(bench_sizes(tmp)) + '\n')
            print('## Recorder throughput (nav_msgs/Odometry)\n')
            rates = [2000, 5000] if args.quick else [1000, 2000, 5000, 8000, 12000, 20000]
            print('\n'.join(bench_recorder(tmp, rates, 1.0 if args.quick else 3.0)) + '\n')
    print(f'load average at the end: {", ".join(f"{v:.2f}" for v in os.getloadavg())}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
