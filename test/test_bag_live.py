"""
Live pipeline: record a running sim_node, then regress the bag offline.

Guards the node-replay contract (doc/node.md, Timing) against the node as it is now, where the
golden bags guard it against the node as it was when they were recorded.

The raw ``cmd_vel`` replay applies each command at the first recorded tick after the
recorder's receive time, the node at the first tick after its own. The default regress bound
assumes the two receive times lie within a tick of each other; on a loaded machine the
recorder can be scheduled several ticks late. The test therefore measures, from the bag, by
how many ticks each change of the replayed input is shifted against the node's own record of
what it applied (``cmd_input_applied``), and checks the replay against the bound that shift
implies (written out below). Where every shift is at most one tick it also checks the
default regress bound; both hold for a correct replay whatever the load, and both fail for a
replay that applies other inputs (limits, timeout, noise, model) or misses a change.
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


def shift_bound(stamps, node_u, replay_u, pose):
    """
    Return (position [m], heading [rad], shifts [ticks]) for inputs shifted change by change.

    Unicycle: the input u = (v, omega) is the body twist. Both sequences (at the tick
    ``stamps`` [ns]) must take the same values in the same order; change j is at tick a_j in
    the node's and b_j in the replay's, k_j = |t(a_j) - t(b_j)| / dt ticks apart. Over those
    ticks the two runs drive with velocities that differ by (dv_j, dw_j), so the heading
    differs by at most sum k_j dt |dw_j| from then on; with
    p1 - p2 = int (v1 - v2) e(th1) + v2 (e(th1) - e(th2)) dt and |e(a) - e(b)| <= |a - b|,
    the position differs by at most sum k_j dt (|dv_j| + |dw_j| s_j), s_j the recorded path
    after min(a_j, b_j). Equal process noise draws cancel. A bound, not an estimate: no
    first-order approximation, no assumption on k_j.
    """
    node_runs, replay_runs = runs(node_u), runs(replay_u)
    assert [v for _, v in replay_runs] == [v for _, v in node_runs], \
        f"replayed inputs {replay_runs} are not the node's {node_runs}"
    path = [0.0]
    for (x0, y0, _), (x1, y1, _) in zip(pose, pose[1:]):
        path.append(path[-1] + math.hypot(x1 - x0, y1 - y0))
    position = heading = 0.0
    shifts = []
    for (a, new), (b, _), (_, old) in zip(node_runs[1:], replay_runs[1:], node_runs):
        k = round(abs(stamps[a] - stamps[b]) / (DT * 1e9))
        dv, dw = abs(new[0] - old[0]), abs(new[1] - old[1])
        position += k * DT * (dv + dw * (path[-1] - path[min(a, b)]))
        heading += k * DT * dw
        shifts.append(k)
    return position + 1e-9, heading + 1e-9, shifts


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
    result = run_replay(regress.build_parser().parse_args([str(bag), '--command', 'cmd_vel']),
                        label='regress')
    t_ns = result.t_ns.tolist()
    ticks = [i for i, t in enumerate(t_ns) if t in applied]
    assert len(ticks) >= len(t_ns) - 2 > 100
    stamps = [t_ns[i] for i in ticks]
    node_u = [applied[t] for t in stamps]
    replay_u = [tuple(result.u_applied[i].tolist()) for i in ticks]
    assert set(node_u) == {(0.0, 0.0), (0.75, 0.8), (0.75, -1.0)}, set(node_u)
    pose = [tuple(p) for p in result.recorded_pose[ticks].tolist()]
    tol_position, tol_heading, shifts = shift_bound(stamps, node_u, replay_u, pose)
    assert len(shifts) == 3, shifts  # start, turn, timeout stop
    position, heading = errors(result)
    print(f'shifts {shifts} ticks; error {position.max():.3e} m / {heading.max():.3e} rad, '
          f'bound {tol_position:.3e} m / {tol_heading:.3e} rad')
    assert position.max() <= tol_position and heading.max() <= tol_heading, shifts
    # The CLI on the same bag: the exact applied-input replay, and for the raw commands the
    # default bound where its assumption held (every shift at most one tick), else the
    # measured one.
    raw = ['--command', 'cmd_vel']
    expect_raw = 'one-tick quantisation bound'
    if max(shifts) > 1:
        raw += ['--tolerance-position', repr(float(tol_position)),
                '--tolerance-heading', repr(float(tol_heading))]
        expect_raw = '(given)'
    for args, expect in ((['--command', 'cmd_input_applied'], 'cmd_input_applied: exact'),
                         (raw, expect_raw)):
        run = subprocess.run([sys.executable, '-m', 'robodyn_ros.cli.regress', str(bag), *args],
                             capture_output=True, text=True, timeout=120)
        assert run.returncode == 0, run.stdout + run.stderr
        assert expect in run.stdout and 'embedded in the bag' in run.stdout
