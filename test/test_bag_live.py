"""
Live pipeline: record a running sim_node, then regress the bag offline.

Guards the node-replay contract (doc/node.md, Timing) against the node as it is now, where the
golden bags guard it against the node as it was when they were recorded.

The raw ``cmd_vel`` replay applies each command at the first recorded tick after the
recorder's receive time, the node at the first tick it runs after its own. The default
regress bound assumes the two lie within a tick of each other; on a loaded machine the
recorder or the node (catching up late ticks) can be several ticks late, and a node that
takes two commands in one late tick applies only the second. The test therefore compares the
raw replay tick by tick with the node's own record of what it applied (``cmd_input_applied``):
the heading error must be exactly the integral of the two yaw-rate sequences' difference,
the position error within the bound written out below; where every change of the input is
at most one tick apart it also checks the default regress bound. These hold for a correct
replay whatever the load, and fail for one that applies other inputs (limits, timeout,
model) or steps differently.
"""

import math
import signal
import subprocess
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
import pytest
from rclpy.duration import Duration
from robodyn_ros.bag import BagReader
from robodyn_ros.bag.compare import errors
from robodyn_ros.cli import regress
from robodyn_ros.cli.common import run_replay
import rosproc
from rosproc import diagnostic_values, stamp_nanoseconds

REPO = rosproc.REPO
DT = 0.02  # [s], unicycle.yaml's publish_rate 50 Hz
TIMEOUT = 0.5  # [s], unicycle.yaml's cmd_vel_timeout


def runs(values):
    """Return [(index, value)] where a sequence takes a new value (its first entry too)."""
    return [(i, v) for i, v in enumerate(values) if i == 0 or v != values[i - 1]]


def input_bound(node_u, replay_u, dth0=0.0, p0=0.0):
    """
    Return per-tick (heading difference [rad], position bound [m]) of two input sequences.

    Unicycle: the input u_k = (v_k, omega_k), applied over the step that tick k closes, is
    the body twist; at tick 0 the runs differ by the heading ``dth0`` [rad] and a position
    ``p0`` [m] apart, and draw the same process noise (additive), which cancels. The
    headings then differ by exactly
    dth_n = dth0 + sum_{k<=n} (omega1_k - omega2_k) dt, linear within each step, and with
    p1 - p2 = int (v1 - v2) e(th1) + v2 (e(th1) - e(th2)) dt and |e(a) - e(b)| <= |a - b|,
    |p1 - p2|_n <= p0 + sum_{k<=n} dt (|v1_k - v2_k| + |v2_k| max(|dth_{k-1}|, |dth_k|)).
    A bound, not an estimate: no first-order term dropped, no assumption on the timing.
    """
    dth, bound = [dth0], [p0]
    for (v2, w2), (v1, w1) in zip(node_u[1:], replay_u[1:]):
        d = dth[-1] + (w1 - w2) * DT
        bound.append(bound[-1] + DT * (abs(v1 - v2) + abs(v2) * max(abs(dth[-1]), abs(d))))
        dth.append(d)
    return dth, bound


@pytest.mark.dds
def test_record_sim_node_and_regress(tmp_path):
    bag = tmp_path / 'live'
    params = tmp_path / 'params.yaml'
    params.write_text((REPO / 'config' / 'unicycle.yaml').read_text()
                      + '    process_noise_std: [0.001, 0.001, 0.002]\n    noise_seed: 3\n')
    with rosproc.allocate_domain() as lease, rosproc.Probe(lease.domain_id) as probe:
        domain = lease.domain_id
        with rosproc.RosProcess(domain, params_files=[str(params)]) as node:
            # Start recording mid-run: the replay must align the noise stream by itself.
            odoms = probe.wait_for('/odom', Odometry, timeout=30.0, count=20)
            rec = rosproc.RosProcess(domain, rosproc.exe_path('record'), args=[
                '-o', str(bag), '-s', 'sqlite3', '--params-file', str(params),
                'cmd_vel', 'cmd_vel_applied', 'cmd_input_applied', 'odom',
                '--type', 'cmd_vel:=geometry_msgs/msg/Twist',
                '--type', 'cmd_vel_applied:=geometry_msgs/msg/TwistStamped',
                '--type', 'cmd_input_applied:=std_msgs/msg/Float64MultiArray',
                '--type', 'odom:=nav_msgs/msg/Odometry'])
            with rec:
                rec.wait_for_output('recording', 30.0)
                pub = probe.publisher('/cmd_vel', Twist)
                probe.wait_until(lambda: pub.get_subscription_count() >= 2, 30.0,
                                 'node and recorder on cmd_vel')
                # A writer-side match does not mean the reader has matched too (a slow
                # machine lost the first commands that way). Zero commands until the node
                # counts one prove its reader works, and move nothing whoever drops them.
                diagnostics = probe.subscribe('/diagnostics', DiagnosticArray)
                warm_up_deadline = time.monotonic() + 30.0
                while not any(int(diagnostic_values(d)['commands accepted']) > 0
                              for d in diagnostics):
                    assert time.monotonic() < warm_up_deadline, 'node never took a command'
                    pub.publish(Twist())
                    probe.spin_for(0.05)
                # Every matched reader (the recorder's too) acknowledged the warm-up.
                assert pub.wait_for_all_acked(Duration(seconds=10.0)), 'warm-up not acked'
                command = Twist()
                for i in range(30):  # 1.5 s of commands beyond the limits (|v| <= 0.75)
                    command.linear.x = 1.0
                    command.angular.z = 0.8 if i < 15 else -1.5
                    pub.publish(command)
                    probe.spin_for(0.05)
                t_last = time.time_ns()
                # The node times out and stops: wait for that tick, then a few more.
                stopped = probe.wait_for(
                    '/odom', Odometry, lambda m: m.twist.twist.linear.x == 0.0 and
                    stamp_nanoseconds(m.header.stamp) > t_last + TIMEOUT * 1e9, timeout=30.0)
                probe.wait_for('/odom', Odometry, count=len(odoms) + 10, timeout=30.0)
                assert stopped
                assert rec.stop(signal.SIGINT, timeout=20.0) == 0, rec.output()
            assert node.stop() == 0
    with BagReader(bag) as reader:
        assert reader.storage == 'sqlite3'
        assert reader.topic('/odom').message_count > 100
        commands = [reader.decode('geometry_msgs/msg/Twist', data).linear.x
                    for _, _, data in reader.messages(['/cmd_vel'])]
        applied = {}  # the node's own record: tick stamp [ns] -> the input it applied
        for _, _, data in reader.messages(['/cmd_input_applied']):
            row = reader.decode('std_msgs/msg/Float64MultiArray', data).data
            applied[int(row[0]) * 1_000_000_000 + int(row[1])] = tuple(row[3:])
    # The recorder heard the warm-up too, so its reader was matched before the run began.
    assert commands[0] == 0.0 and commands.count(1.0) == 30, commands
    # The raw commands replayed in-process, as regress does, against the node's record.
    args = regress.build_parser().parse_args([str(bag), '--command', 'cmd_vel'])
    args.bag, = args.bags  # one bag, as regress.replay_bags gives each
    result = run_replay(args, label='regress')
    # From the first compared tick whose input the recorder has (it may have matched
    # cmd_input_applied a few ticks after odom) to the last (stopped between a tick's odom
    # and its cmd_input_applied), every tick and its input.
    all_ns = result.t_ns.tolist()
    n0 = next(i for i, t in enumerate(all_ns) if t in applied)
    n1 = max(i for i, t in enumerate(all_ns) if t in applied) + 1
    t_ns = all_ns[n0:n1]
    assert n0 <= 25 and len(all_ns) - n1 <= 25 and len(t_ns) > 100, (n0, n1, len(all_ns))
    assert all(t in applied for t in t_ns), 'ticks without their input'
    assert all(b - a == round(DT * 1e9) for a, b in zip(t_ns, t_ns[1:])), 'ticks missing'
    node_u = [applied[t] for t in t_ns]
    replay_u = [tuple(u) for u in result.u_applied[n0:n1].tolist()]
    assert set(node_u) == {(0.0, 0.0), (0.75, 0.8), (0.75, -1.0)}, set(node_u)
    assert set(replay_u) == set(node_u), set(replay_u)
    position, heading = (e[n0:n1] for e in errors(result))
    dyaw = float(result.pose[n0, 2] - result.recorded_pose[n0, 2])
    dth, bound = input_bound(node_u, replay_u, math.remainder(dyaw, math.tau),
                             float(position[0]))
    for n, (e_p, e_h) in enumerate(zip(position.tolist(), heading.tolist())):
        assert abs(e_h - abs(math.remainder(dth[n], math.tau))) <= 1e-9, (n, e_h, dth[n])
        assert e_p <= bound[n] + 1e-9, (n, e_p, bound[n])
    # The changes (start, turn, timeout stop; more where the starved probe left a gap longer
    # than the timeout) and by how many ticks each moved, where both runs took the same ones.
    node_runs, replay_runs = runs(node_u), runs(replay_u)
    same = [v for _, v in node_runs] == [v for _, v in replay_runs]
    shifts = [abs(a - b) for (a, _), (b, _) in zip(node_runs, replay_runs)] if same else None
    print(f'shifts {shifts} ticks; error {position.max():.3e} m / {heading.max():.3e} rad, '
          f'bound {max(bound):.3e} m / {max(map(abs, dth)):.3e} rad')
    # The CLI on the same bag: the exact applied-input replay, and for the raw commands the
    # default bound where its assumption held (every change at most one tick apart), else
    # the bound just checked.
    raw = ['--command', 'cmd_vel']
    expect_raw = 'one-tick quantisation bound'
    if not same or max(shifts) > 1:
        raw += ['--tolerance-position', repr(float(max(bound)) + 1e-9),
                '--tolerance-heading', repr(float(max(map(abs, dth))) + 1e-9)]
        expect_raw = '(given)'
    for args, expect in ((['--command', 'cmd_input_applied'], 'cmd_input_applied: exact'),
                         (raw, expect_raw)):
        run = subprocess.run([sys.executable, '-m', 'robodyn_ros.cli.regress', str(bag), *args],
                             capture_output=True, text=True, timeout=120)
        assert run.returncode == 0, run.stdout + run.stderr
        assert expect in run.stdout and 'embedded in the bag' in run.stdout
