"""
Benchmark sim_node (issue 3): rate, jitter, CPU per tick, cmd_vel -> odom latency, flood.

    ./robodyn bench bench_node [--rates 50,100,500,1000] [--window 5] [--priority 50]
                               [--spin 0] [--driver timer] [--param NAME:=VALUE ...]

Per rate, the installed sim_node (unicycle, default outputs: odom, pose, joint_states,
cmd_vel_applied, cmd_input_applied, ground_truth, the odom -> base TF; ``--param
enable_odom_tf:=false --param publish_ground_truth:=false`` switches the last two off)
runs as its own process on a private domain, and this script measures:

- ticks/s achieved: odom messages received per second here, and the node's own count;
- period jitter |period - dt| (p50, p99, max): at the receiver (receipt times, includes DDS
  delivery) and inside the node (tick start times, from its diagnostics: the worst and the
  median 1 s window); beside each window a bare Python loop sleeping to the same deadlines
  (``--bare``, no ROS) gives the machine's own jitter at that moment;
- CPU time per tick of the node process (all threads, /proc/<pid>/task/*/schedstat) against
  the floor: a bare rclpy node (a ``create_timer`` publishing the same four messages with
  fresh stamps) at the same rate;
- cmd_vel -> odom latency (p50, p99): a Twist with a unique linear.x sent every 50 ms plus a
  random part of a period (not phase-locked to the ticks), timed until the first odom whose
  twist carries it, at this process's DDS reader (middleware receive stamp) and at its
  callback; the floor is a bare rclpy echo node that publishes the odom from inside its
  cmd_vel callback (``--echo``);
- the rate under a 5 kHz cmd_vel flood from a separate process.

Prints tables; asserts nothing (performance is not a test).
"""

from __future__ import annotations

import argparse
import os
import pathlib
import random
import signal
import subprocess
import sys
import time

from benchtools import cpu_ns, spin_child
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
import yaml

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent / 'test'))
import rosproc  # noqa: E402, I100

QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
FLOOD_HZ = 5000.0
DRIVER = ''  # '' = the node's default; 'timer' = the executor-timer driver (comparison)
PRIORITY = 0  # the node's tick_thread_priority (SCHED_FIFO; 0 = normal scheduling)
SPIN = None  # the node's tick_spin [s] (None: its default)
EXTRA: dict = {}  # further node parameters (--param NAME:=VALUE), e.g. outputs switched off


def pct(values: list[float], q: float) -> float:
    """Return the q-quantile (nearest rank) of values, NaN if empty."""
    if not values:
        return float('nan')
    data = sorted(values)
    return data[min(len(data) - 1, int(q * len(data)))]


class Receiver:
    """Timestamps odom arrivals in the benchmark process."""

    def __init__(self, probe: rosproc.Probe) -> None:
        """Subscribe to odom and diagnostics."""
        self.probe = probe
        self.times: list[int] = []
        # (callback time [ns, monotonic], middleware receive time [ns, system], linear.x)
        self.odoms: list[tuple[int, int, float]] = []
        self.diags: list[dict[str, str]] = []
        probe.node.create_subscription(Odometry, 'odom', self._on_odom, QOS)
        probe.node.create_subscription(DiagnosticArray, 'diagnostics', self._on_diag, QOS)

    def _on_odom(self, msg: Odometry, info: dict) -> None:
        now = time.monotonic_ns()
        self.times.append(now)
        self.odoms.append((now, info['received_timestamp'], msg.twist.twist.linear.x))

    def _on_diag(self, msg: DiagnosticArray) -> None:
        self.diags.append(rosproc.diagnostic_values(msg))

    def reset(self) -> None:
        """Forget what was received."""
        self.times.clear()
        self.odoms.clear()
        self.diags.clear()


def rate_and_jitter(times: list[int], rate: float, window: float) -> dict[str, float]:
    """Return received rate and receipt-period jitter stats [ms]."""
    dt_ns = 1e9 / rate
    jit = [abs((b - a) - dt_ns) * 1e-6 for a, b in zip(times, times[1:])]
    return {'rx_hz': len(times) / window, 'jit_p50': pct(jit, 0.5), 'jit_p99': pct(jit, 0.99),
            'jit_max': max(jit) if jit else float('nan')}


def node_diag(diags: list[dict[str, str]]) -> dict[str, float]:
    """Return the node's own achieved rate, skipped ticks and worst-window jitter [ms]."""
    if not diags:
        return {}
    rates = [float(d['achieved rate [Hz]']) for d in diags[1:]] or [float('nan')]
    jit = [[float(v) for v in d['tick period jitter p50/p99/max [ms]'].split('/')]
           for d in diags if 'tick period jitter p50/p99/max [ms]' in d]
    out = {'node_hz': sum(rates) / len(rates), 'skipped': float(diags[-1]['skipped ticks'])}
    if jit:
        out.update(node_jit_p50=max(j[0] for j in jit), node_jit_p99=max(j[1] for j in jit),
                   node_jit_max=max(j[2] for j in jit),
                   node_jit_p99_median=pct([j[1] for j in jit], 0.5))
    return out


def start_bare(rate: float, window: float) -> subprocess.Popen:
    """Start the bare sleep loop (``--bare``) for ``window`` s at ``rate`` in its own process."""
    return subprocess.Popen([sys.executable, __file__, '--bare', f'{rate}:{window}'],
                            stdout=subprocess.PIPE, text=True)


def bare_result(bare: subprocess.Popen) -> dict[str, float]:
    """Wait for the bare loop; return its jitter as bare_p50 / bare_p99 / bare_max [ms]."""
    out, _ = bare.communicate(timeout=30.0)
    return {f'bare_{k}': float(v) for k, v in zip(('p50', 'p99', 'max'), out.split())}


def measure_steady(proc_pid: int, rx: Receiver, rate: float, window: float
                   ) -> dict[str, float]:
    """
    Measure rate, jitter and CPU per tick over a window without commands.

    A bare sleep loop (``--bare``, its own process) runs through the same window, so its
    jitter is the machine's floor under the same conditions.
    """
    rx.probe.spin_for(1.0)
    rx.reset()
    bare = start_bare(rate, window)
    c0, t0 = cpu_ns(proc_pid), time.monotonic()
    rx.probe.spin_for(window)
    c1, t1 = cpu_ns(proc_pid), time.monotonic()
    res = rate_and_jitter(rx.times, rate, t1 - t0)
    res.update(bare_result(bare))
    ticks = rate * (t1 - t0)
    res['cpu_us'] = (c1 - c0) / ticks * 1e-3
    res['cpu_pct'] = (c1 - c0) / ((t1 - t0) * 1e9) * 100
    res.update(node_diag(rx.diags))
    return res


def run_bare(spec: str) -> None:
    """
    Child mode: print the period jitter p50 p99 max [ms] of a bare sleep loop (``RATE:S``).

    No ROS: what this machine's scheduler gives any process, the floor under every jitter
    figure of the node.
    """
    rate, window = (float(v) for v in spec.split(':'))
    dt_ns = round(1e9 / rate)
    m0 = time.monotonic_ns()
    late = []
    for k in range(1, int(rate * window) + 1):
        remaining = m0 + k * dt_ns - time.monotonic_ns()
        if remaining > 0:
            time.sleep(remaining * 1e-9)
        late.append(time.monotonic_ns() - (m0 + k * dt_ns))
    jit = [abs(b - a) * 1e-6 for a, b in zip(late, late[1:])]
    print(f'{pct(jit, 0.5):.6f} {pct(jit, 0.99):.6f} {max(jit):.6f}', flush=True)


def measure_latency(rx: Receiver, rate: float, window: float) -> dict[str, float]:
    """Send Twists with unique linear.x at about 20 Hz; time the first odom carrying each."""
    pub = rx.probe.publisher('cmd_vel', Twist)
    rx.probe.wait_for_subscriber('cmd_vel', Twist)
    sent: dict[float, tuple[int, int]] = {}  # linear.x -> (monotonic, system) send time
    rx.reset()
    # A fixed 50 ms gap is a whole number of periods at every rate benchmarked: every command
    # would land at the same phase of the tick. A random extra gap of up to one period
    # spreads them over the period, so the percentiles are those of an unsynchronised sender.
    phase = random.Random(1)
    end = time.monotonic() + window
    k = 0
    while time.monotonic() < end:
        k += 1
        msg = Twist()
        msg.linear.x = 1e-3 * k
        sent[msg.linear.x] = (time.monotonic_ns(), time.time_ns())
        pub.publish(msg)
        rx.probe.spin_for(0.05 + phase.uniform(0.0, 1.0 / rate))
    rx.probe.spin_for(1.2)  # one more diagnostics message
    inside = [[float(v) for v in d['command to tick latency p50/p99/max [ms]'].split('/')]
              for d in rx.diags if 'command to tick latency p50/p99/max [ms]' in d]
    lat: dict[float, tuple[float, float]] = {}
    for t_cb, t_dds, v in rx.odoms:
        if v in sent and v not in lat:
            lat[v] = ((t_cb - sent[v][0]) * 1e-6, (t_dds - sent[v][1]) * 1e-6)
    at_reader = [a for _, a in lat.values()]
    at_callback = [c for c, _ in lat.values()]
    return {'lat_p50': pct(at_reader, 0.5), 'lat_p99': pct(at_reader, 0.99),
            'cb_p50': pct(at_callback, 0.5), 'cb_p99': pct(at_callback, 0.99),
            'lat_n': len(lat), 'lat_sent': len(sent),
            'node_lat_p50': max((i[0] for i in inside), default=float('nan')),
            'node_lat_max': max((i[2] for i in inside), default=float('nan'))}


def measure_flood(domain: int, proc_pid: int, rx: Receiver, rate: float, window: float
                  ) -> dict[str, float]:
    """Measure the tick rate while another process floods cmd_vel at FLOOD_HZ."""
    flood = subprocess.Popen([sys.executable, __file__, '--flood', str(window + 2.0)],
                             env=rosproc.ros_env(domain), stdout=subprocess.PIPE, text=True)
    try:
        rx.probe.spin_for(1.0)
        rx.reset()
        bare = start_bare(rate, window)
        c0, t0 = cpu_ns(proc_pid), time.monotonic()
        rx.probe.spin_for(window)
        c1, t1 = cpu_ns(proc_pid), time.monotonic()
        bare_res = bare_result(bare)
        out, _ = flood.communicate(timeout=30.0)
    finally:
        if flood.poll() is None:
            flood.kill()
    res = rate_and_jitter(rx.times, rate, t1 - t0)
    res.update(bare_res)
    res['cpu_pct'] = (c1 - c0) / ((t1 - t0) * 1e9) * 100
    res['flood_hz'] = float(out.strip().splitlines()[-1]) if out.strip() else float('nan')
    res.update(node_diag(rx.diags))
    return res


def run_floor(rate: float) -> None:
    """Child mode: a bare rclpy node publishing the same four messages at ``rate``."""
    import rclpy
    rclpy.init()
    node = rclpy.create_node('floor')
    pubs = [(node.create_publisher(Odometry, 'odom', QOS), Odometry()),
            (node.create_publisher(PoseStamped, 'pose', QOS), PoseStamped()),
            (node.create_publisher(JointState, 'joint_states', QOS),
             JointState(name=['l', 'r'], position=[0.0, 0.0], velocity=[0.0, 0.0])),
            (node.create_publisher(TwistStamped, 'cmd_vel_applied', QOS), TwistStamped())]
    clock = node.get_clock()

    def on_timer() -> None:
        stamp = clock.now().to_msg()
        for pub, msg in pubs:
            msg.header.stamp = stamp
            pub.publish(msg)

    node.create_timer(1.0 / rate, on_timer)
    spin_child(node)


def run_echo() -> None:
    """Child mode: a bare rclpy node that answers each cmd_vel with an odom at once."""
    import rclpy
    rclpy.init()
    node = rclpy.create_node('echo')
    pub = node.create_publisher(Odometry, 'odom', QOS)
    odom = Odometry()

    def on_cmd(msg: Twist) -> None:
        odom.twist.twist.linear.x = msg.linear.x
        pub.publish(odom)

    node.create_subscription(Twist, 'cmd_vel', on_cmd, QOS)
    spin_child(node)


def measure_echo(window: float) -> dict[str, float]:
    """Measure the cmd_vel -> odom latency floor: the bare echo node, no tick to wait for."""
    with rosproc.allocate_domain() as lease, \
            rosproc.RosProcess(lease.domain_id, sys.executable, args=[__file__, '--echo']) \
            as echo, rosproc.Probe(lease.domain_id) as probe:
        rx = Receiver(probe)
        pub = probe.publisher('cmd_vel', Twist)
        deadline = time.monotonic() + 20.0
        while not rx.odoms and time.monotonic() < deadline:  # both directions matched
            pub.publish(Twist())
            probe.spin_for(0.05)
        out = measure_latency(rx, 1000.0, window)
        echo.stop(signal.SIGINT)
    return out


def run_flood(duration: float) -> None:
    """Child mode: publish cmd_vel at FLOOD_HZ for ``duration`` s; print the achieved rate."""
    import rclpy
    rclpy.init()
    node = rclpy.create_node('flood')
    pub = node.create_publisher(Twist, 'cmd_vel', QOS)
    msg = Twist()
    msg.linear.x = 0.1
    end_wait = time.monotonic() + 5.0
    while pub.get_subscription_count() == 0 and time.monotonic() < end_wait:
        time.sleep(0.01)
    period = int(1e9 / FLOOD_HZ)
    t0 = time.monotonic_ns()
    n = 0
    while time.monotonic_ns() - t0 < duration * 1e9:
        pub.publish(msg)
        n += 1
        wait = t0 + n * period - time.monotonic_ns()
        if wait > 0:
            time.sleep(wait * 1e-9)
    print(n / ((time.monotonic_ns() - t0) * 1e-9), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


def bench_rate(rate: float, window: float) -> dict[str, dict[str, float]]:
    """Run every measurement at one rate; return them by phase."""
    out: dict[str, dict[str, float]] = {}
    params = {'model': 'unicycle', 'publish_rate': rate, 'cmd_vel_timeout': 0.0,
              'tick_thread_priority': PRIORITY}
    if SPIN is not None:
        params['tick_spin'] = SPIN
    params.update(EXTRA)
    env = {'ROBODYN_TICK_DRIVER': DRIVER} if DRIVER else None
    with rosproc.sim_session(params, ready_topic=None, env=env) as (proc, probe):
        rx = Receiver(probe)  # the only odom subscription here (receiver cost matters)
        probe.wait_until(lambda: len(rx.times) > 0, 20.0, 'sim_node odom')
        out['steady'] = measure_steady(proc.proc.pid, rx, rate, window)
        out['latency'] = measure_latency(rx, rate, window)
        out['flood'] = measure_flood(probe.context.get_domain_id(), proc.proc.pid, rx, rate,
                                     window)
        for line in proc.output().splitlines():
            if '[WARN]' in line or '[ERROR]' in line:
                print(f'  node at {rate:g} Hz: {line}', flush=True)
    with rosproc.allocate_domain() as lease, \
            rosproc.RosProcess(lease.domain_id, sys.executable,
                               args=[__file__, '--floor', str(rate)]) as floor, \
            rosproc.Probe(lease.domain_id) as probe:
        rx = Receiver(probe)
        probe.wait_until(lambda: len(rx.times) > 0, 10.0, 'floor odom')
        out['floor'] = measure_steady(floor.proc.pid, rx, rate, window)
        floor.stop(signal.SIGINT)
    return out


def _triple(res: dict[str, float], prefix: str) -> str:
    """Format ``prefix``p50 / p99 / max of a result [ms]."""
    return ' / '.join(f'{res.get(prefix + q, float("nan")):.3f}' for q in ('p50', 'p99', 'max'))


def main() -> None:
    """Run the benchmark and print the tables."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--rates', default='50,100,500,1000')
    parser.add_argument('--window', type=float, default=5.0, help='seconds per measurement')
    parser.add_argument('--floor', type=float, help=argparse.SUPPRESS)
    parser.add_argument('--flood', type=float, help=argparse.SUPPRESS)
    parser.add_argument('--bare', help=argparse.SUPPRESS)
    parser.add_argument('--echo', action='store_true', help=argparse.SUPPRESS)
    parser.add_argument('--driver', default='', choices=['', 'thread', 'timer'],
                        help='wall-clock tick driver of the node (default: its default)')
    parser.add_argument('--priority', type=int, default=0,
                        help='tick_thread_priority of the node (SCHED_FIFO 1..99; 0 = off)')
    parser.add_argument('--spin', type=float, default=None,
                        help='tick_spin of the node [s] (default: its default)')
    parser.add_argument('--param', action='append', default=[], metavar='NAME:=VALUE',
                        help='a further node parameter (repeatable; true / false / numbers '
                        'as YAML reads them), e.g. enable_odom_tf:=false to compare the '
                        'node without an output')
    args, _ = parser.parse_known_args()
    global DRIVER, PRIORITY, SPIN
    DRIVER, PRIORITY, SPIN = args.driver, args.priority, args.spin
    for item in args.param:
        name, sep, value = item.partition(':=')
        if not sep or not name:
            parser.error(f'--param takes NAME:=VALUE, got {item!r}')
        EXTRA[name] = yaml.safe_load(value)
    if args.floor:
        run_floor(args.floor)
        return
    if args.flood:
        run_flood(args.flood)
        return
    if args.bare:
        run_bare(args.bare)
        return
    if args.echo:
        run_echo()
        return
    rates = [float(r) for r in args.rates.split(',')]
    print(f'bench_node: {os.cpu_count()} cores, window {args.window:g} s per measurement, '
          f'driver {DRIVER or "default"}, tick_thread_priority {PRIORITY}, '
          f'tick_spin {"default" if SPIN is None else SPIN}'
          + ''.join(f', {name}:={value!r}' for name, value in EXTRA.items()), flush=True)
    echo = measure_echo(args.window)
    results = {}
    for rate in rates:
        t0 = time.monotonic()
        results[rate] = bench_rate(rate, args.window)
        print(f'  {rate:g} Hz done in {time.monotonic() - t0:.0f} s', flush=True)

    print('\nRate and period jitter (no commands); jitter = |period - dt| [ms]')
    print('floors: the bare rclpy timer node received here (its own window), and a bare '
          'Python loop sleeping to the same deadlines (no ROS) in the same window as each')
    print('| rate [Hz] | received [Hz] | % of target | node [Hz] | skipped | '
          'rx jitter p50 / p99 / max | node jitter p50 / p99 / max (worst 1 s window) | '
          'node jitter p99 (median 1 s window) | bare loop beside the node | floor rx jitter | '
          'bare loop beside the floor |')
    print('|---|---|---|---|---|---|---|---|---|---|---|')
    for rate, r in results.items():
        s, f = r['steady'], r['floor']
        print(f'| {rate:g} | {s["rx_hz"]:.1f} | {100 * s["rx_hz"] / rate:.1f} | '
              f'{s.get("node_hz", float("nan")):.1f} | {s.get("skipped", 0):.0f} | '
              f'{s["jit_p50"]:.3f} / {s["jit_p99"]:.3f} / {s["jit_max"]:.3f} | '
              f'{s.get("node_jit_p50", float("nan")):.3f} / '
              f'{s.get("node_jit_p99", float("nan")):.3f} / '
              f'{s.get("node_jit_max", float("nan")):.3f} | '
              f'{s.get("node_jit_p99_median", float("nan")):.3f} | {_triple(s, "bare_")} | '
              f'{_triple(f, "jit_")} | {_triple(f, "bare_")} |')

    print('\nCPU time per tick (node process, all threads) against the floor (bare rclpy '
          'timer, same 4 messages)')
    print('| rate [Hz] | sim_node [us/tick] | CPU [%] | floor [us/tick] | floor CPU [%] | '
          'floor received [Hz] | ratio |')
    print('|---|---|---|---|---|---|---|')
    for rate, r in results.items():
        s, f = r['steady'], r['floor']
        print(f'| {rate:g} | {s["cpu_us"]:.1f} | {s["cpu_pct"]:.1f} | {f["cpu_us"]:.1f} | '
              f'{f["cpu_pct"]:.1f} | {f["rx_hz"]:.1f} | {s["cpu_us"] / f["cpu_us"]:.2f} |')

    print('\ncmd_vel -> odom latency [ms] (Twist every 50 ms + a random part of a period, '
          'first odom applying it)')
    print('publish -> odom in the DDS reader here (middleware receive stamp), and -> the '
          'rclpy callback here (adds the delay of this executor)')
    print('| rate [Hz] | reader p50 | reader p99 | target (period + 1 ms) | callback p50 | '
          'callback p99 | matched / sent | in node: arrival -> tick, worst-window p50 / max |')
    print('|---|---|---|---|---|---|---|---|')
    for rate, r in results.items():
        lat = r['latency']
        print(f'| {rate:g} | {lat["lat_p50"]:.2f} | {lat["lat_p99"]:.2f} | '
              f'{1e3 / rate + 1:.2f} | {lat["cb_p50"]:.2f} | {lat["cb_p99"]:.2f} | '
              f'{lat["lat_n"]} / {lat["lat_sent"]} | '
              f'{lat["node_lat_p50"]:.2f} / {lat["node_lat_max"]:.2f} |')
    print(f'| echo floor | {echo["lat_p50"]:.2f} | {echo["lat_p99"]:.2f} | - | '
          f'{echo["cb_p50"]:.2f} | {echo["cb_p99"]:.2f} | {echo["lat_n"]} / {echo["lat_sent"]} '
          '| - |')
    print('(echo floor: a bare rclpy node publishing an odom from inside its cmd_vel callback: '
          'the DDS and rclpy round trip, no tick to wait for)')

    print(f'\nUnder a {FLOOD_HZ:g} Hz cmd_vel flood (separate process)')
    print('| rate [Hz] | flood achieved [Hz] | received [Hz] | % of target | node [Hz] | '
          'node CPU [%] | rx jitter p99 [ms] | node jitter p99 / max [ms] | '
          'bare loop beside p99 / max [ms] |')
    print('|---|---|---|---|---|---|---|---|---|')
    for rate, r in results.items():
        fl = r['flood']
        print(f'| {rate:g} | {fl["flood_hz"]:.0f} | {fl["rx_hz"]:.1f} | '
              f'{100 * fl["rx_hz"] / rate:.1f} | {fl.get("node_hz", float("nan")):.1f} | '
              f'{fl["cpu_pct"]:.1f} | {fl["jit_p99"]:.3f} | '
              f'{fl.get("node_jit_p99", float("nan")):.3f} / '
              f'{fl.get("node_jit_max", float("nan")):.3f} | '
              f'{fl["bare_p99"]:.3f} / {fl["bare_max"]:.3f} |')


if __name__ == '__main__':
    main()
