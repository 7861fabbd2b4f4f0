"""
Fleet bags: record, regress, replay and plot find every robot of a fleet node's bag.

``test/data/fleet_mixed`` is a golden bag made by ``tools/record_golden.sh fleet_mixed``: one
fleet node (config/fleet.yaml with robots tb0, a diff_drive, and car0, a bicycle), the
project's ``record`` taking the robots from the parameter file, each robot driven on its own
``NAME/cmd_vel``. Each robot's ``cmd_input_applied`` must replay its recorded odometry to
1e-9 m through its own parameters; the raw commands within the quantisation bound. The live
test records a running fleet node with ``record --fleet`` (robots and parameters read from the
node) and regresses every robot.
"""

import math
from pathlib import Path
import signal
import subprocess
import sys
import time

from geometry_msgs.msg import Twist
import matplotlib.image
import pytest
from rclpy.duration import Duration
from robodyn_ros.bag import BagReader
from robodyn_ros.bag.compare import compare, path_length
from robodyn_ros.bag.fleet import detect_robots, robot_topics
from robodyn_ros.bag.recording import load_recording
from robodyn_ros.bag.replay import replay
from robodyn_ros.cli import record
from robodyn_ros.cli.common import (
    CliError, EMBEDDED_PARAMS_KEY, load_fleet, load_spec, load_values, parse_params_yaml)
from robodyn_ros.node.params import robot_seed
import rosproc
import yaml

REPO = Path(__file__).resolve().parent.parent
BAG = REPO / 'test' / 'data' / 'fleet_mixed'
ROBOTS = {'tb0': 'diff_drive', 'car0': 'bicycle'}


def _cli(tool, *args):
    return subprocess.run([sys.executable, '-m', f'robodyn_ros.cli.{tool}', *map(str, args)],
                          capture_output=True, text=True, timeout=180)


def _embedded():
    with BagReader(BAG) as reader:
        return reader.custom_data[EMBEDDED_PARAMS_KEY]


def _replays(command):
    with BagReader(BAG) as reader:
        configs, _ = load_fleet(None, (), reader.custom_data[EMBEDDED_PARAMS_KEY])
        prefixes = robot_topics(reader, list(configs))
        results = {}
        for robot, config in configs.items():
            spec = config.robot
            rec = load_recording(reader, command_topic=command, robot=prefixes[robot].strip('/'),
                                 timeout=spec.cmd_vel_timeout, wheel_params=spec.params,
                                 model=spec.model)
            results[robot] = replay(rec, spec)
    return prefixes, results


def test_fleet_golden_bag_replays_every_robot_exactly():
    prefixes, results = _replays('cmd_input_applied')
    assert prefixes == {'tb0': '/tb0/', 'car0': '/car0/'}
    file = yaml.safe_load(_embedded())['robodyn_sim']['ros__parameters']
    for robot, model in ROBOTS.items():
        result = results[robot]
        assert result.spec.model == model
        comparison = compare(result)
        assert comparison.tolerance_source == f'{robot}/cmd_input_applied: exact'
        assert comparison.ticks > 300
        assert comparison.max_position_error <= 1e-9, comparison.lines()
        assert comparison.max_heading_error <= 1e-9, comparison.lines()
        # The robot's own topics: it started where the file puts it, moved and turned.
        pose = file[robot]['initial_pose']
        assert result.recorded_pose[0, :2].tolist() == pytest.approx(
            [pose['x'], pose['y']], abs=1e-9)
        assert path_length(result.recorded_pose)[-1] > 1.0
        assert abs(result.recorded_twist[:, 1]).max() > 0.5
    # The per-robot parameters are the file's: car0's wheelbase, tb0's node-level geometry.
    assert results['car0'].spec.params['wheelbase'] == file['car0']['wheelbase']
    assert results['tb0'].spec.params['wheel_separation'] == file['wheel_separation']


def test_fleet_golden_raw_commands_within_the_bound():
    _, results = _replays('cmd_vel')
    for robot in ROBOTS:
        comparison = compare(results[robot])
        assert comparison.tolerance_source == 'one-tick quantisation bound'
        assert comparison.passed, comparison.lines()


def test_regress_reports_each_robot_and_fails_if_any_fails():
    run = _cli('regress', BAG)
    assert run.returncode == 0, run.stdout + run.stderr
    assert run.stdout.count('result: PASS') == 3  # each robot, then the fleet
    for robot, model in ROBOTS.items():
        assert f'== robot {robot}: PASS' in run.stdout
        assert f'robot {robot}: /{robot}/cmd_input_applied through {model}' in run.stdout
    assert 'fleet: 2 robot(s), all passed' in run.stdout
    # One robot's parameter wrong: that robot fails, the other passes, exit 1.
    bad = _cli('regress', BAG, '-p', 'car0.wheelbase:=0.5')
    assert bad.returncode == 1, bad.stdout + bad.stderr
    assert '== robot car0: FAIL' in bad.stdout and '== robot tb0: PASS' in bad.stdout
    assert 'fleet: 2 robot(s), 1 failed: car0' in bad.stdout
    # The node's value does not reach a robot that sets its own (car0's wheelbase).
    assert _cli('regress', BAG, '-p', 'wheelbase:=0.5').returncode == 0


def test_regress_one_chosen_robot_and_bad_choices():
    run = _cli('regress', BAG, '--robot', 'car0', '--command', 'cmd_vel')
    assert run.returncode == 0, run.stdout + run.stderr
    assert '== robot car0: PASS' in run.stdout and 'tb0' not in run.stdout
    assert 'one-tick quantisation bound' in run.stdout
    bad = _cli('regress', BAG, '--robot', 'car9')
    assert bad.returncode == 2 and bad.stdout == ''
    assert bad.stderr.strip() == ('regress: error: --robot car9: not a robot of this fleet; '
                                  'its robots: tb0, car0')
    single = _cli('regress', REPO / 'test' / 'data' / 'bicycle_circle', '--robot', 'car0')
    assert single.returncode == 2 and len(single.stderr.strip().splitlines()) == 1
    assert "robot 'car0' has no odometry" in single.stderr


def test_replay_each_robot_and_write_one(tmp_path):
    run = _cli('replay', BAG)
    assert run.returncode == 0, run.stdout + run.stderr
    assert '== robot tb0' in run.stdout and '== robot car0' in run.stdout
    # Every replayed robot into the one bag (issue 12: was exit 2 naming --robot), under its
    # recorded names; regress finds the fleet in it again (test_bag_fleet_joint's round trip
    # also copies the commands).
    both = _cli('replay', BAG, '-o', tmp_path / 'both')
    assert both.returncode == 0, both.stdout + both.stderr
    with BagReader(tmp_path / 'both') as reader:
        assert sorted(reader.topics) == ['/car0/odom', '/car0/pose', '/tb0/odom', '/tb0/pose']
        for robot in ROBOTS:
            xs = [reader.decode('nav_msgs/msg/Odometry', d).pose.pose.position.x
                  for _, _, d in reader.messages([f'/{robot}/odom'])]
            assert xs == _replays('cmd_input_applied')[1][robot].pose[:, 0].tolist()
    again = _cli('regress', tmp_path / 'both', '--odometry-only')
    assert again.returncode == 0, again.stdout + again.stderr
    assert 'fleet: 2 robot(s), all passed' in again.stdout
    out = tmp_path / 'car0'
    one = _cli('replay', BAG, '--robot', 'car0', '-o', out)
    assert one.returncode == 0, one.stdout + one.stderr
    _, results = _replays('cmd_input_applied')
    with BagReader(out) as reader:
        assert sorted(reader.topics) == ['/car0/odom', '/car0/pose']
        xs = [reader.decode('nav_msgs/msg/Odometry', d).pose.pose.position.x
              for _, _, d in reader.messages(['/car0/odom'])]
    assert xs == results['car0'].pose[:, 0].tolist()


def test_plot_draws_every_path(tmp_path):
    from robodyn_ros.cli.plot import draw_fleet
    from robodyn_ros.cli.common import RobotReplay
    out = tmp_path / 'fleet.png'
    run = _cli('plot', BAG, '-o', out)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == f'wrote {out}: tb0, car0'
    assert matplotlib.image.imread(out).shape[:2] == (990, 1430)
    prefixes, results = _replays('cmd_input_applied')
    fig = draw_fleet([RobotReplay(r, prefixes[r], results[r]) for r in ROBOTS], 'fleet')
    lines = {line.get_label(): line for line in fig.axes[0].lines}
    for robot in ROBOTS:
        recorded = results[robot].recorded_pose
        assert lines[f'{robot} recorded'].get_xydata().tolist() == recorded[:, :2].tolist()
        assert lines[f'{robot} replayed'].get_xydata().tolist() == \
            results[robot].pose[:, :2].tolist()


def test_load_spec_per_robot_of_the_fleet_config():
    """config/fleet.yaml: each robot's spec from the one table (no 'unknown' per-robot keys)."""
    path = REPO / 'config' / 'fleet.yaml'
    file = yaml.safe_load(path.read_text())['robodyn_sim']['ros__parameters']
    configs, source = load_fleet(str(path))
    assert list(configs) == file['robots'] and source == str(path)
    for robot in file['robots']:
        spec, _ = load_spec(str(path), (), robot=robot)
        own = file[robot]
        assert spec.model == own.get('model', file['model'])
        assert spec.x0[:2] == (own['initial_pose']['x'], own['initial_pose']['y'])
        assert spec.noise_seed == robot_seed(0, robot)  # the node's seed 0 + CRC-32 of name
        assert spec.odom_frame_id == f'{robot}/odom' and spec.base_frame_id == \
            f'{robot}/base_link'
        if spec.model == 'bicycle':
            assert spec.params['wheelbase'] == own['wheelbase']
            assert spec.limits is not None
    spec, _ = load_spec(str(path), ['car1.wheelbase:=0.5'], robot='car1')
    assert spec.params['wheelbase'] == 0.5
    # A one-robot file knows no per-robot parameters, as the node's single robot.
    text = (REPO / 'config' / 'unicycle.yaml').read_text() + '    tb0:\n      wheel_radius: 0.05\n'
    assert 'tb0.wheel_radius' in parse_params_yaml(text, 'unicycle.yaml')
    with pytest.raises(CliError, match=r'unknown sim_node parameter\(s\): tb0.wheel_radius'):
        load_values(None, (), text)


def test_detect_robots_without_parameters():
    with BagReader(BAG) as reader:
        assert detect_robots(reader) == ['car0', 'tb0']


def test_record_fleet_topics_and_bad_input(capsys):
    topics = record.fleet_topics(['a', 'b'], None)
    assert '/a/odom' in topics and '/b/cmd_input_applied' in topics and '/tf' in topics
    assert '/a/tf' not in topics and '/map' in topics and '/a/map' not in topics
    assert topics.count('/tf') == 1
    assert record.fleet_topics(['a', 'b'], ['odom', '/tf']) == ['/a/odom', '/b/odom', '/tf']
    assert record._parse_hints(['odom:=nav_msgs/msg/Odometry'], ['/a/odom', '/b/odom'],
                               ['a', 'b']) == {'/a/odom': 'nav_msgs/msg/Odometry',
                                               '/b/odom': 'nav_msgs/msg/Odometry'}
    assert record.file_robots((REPO / 'config' / 'fleet.yaml').read_text(), 'fleet.yaml') == \
        ['tb0', 'tb1', 'tb2', 'car0', 'car1', 'car2']
    assert record.file_robots((REPO / 'config' / 'bicycle.yaml').read_text(), 'b.yaml') == []
    for argv, says in ((['--robots', 'a,1b'], "'1b' is not a valid robot name"),
                       (['--robots', 'a,a'], "'a' is given twice"),
                       (['--robots', 'a', '--fleet'], '--fleet takes the robots from the node')):
        assert record.main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith('record: error: ') and says in err and '\n' not in err


@pytest.mark.dds
def test_record_a_live_fleet_and_regress_every_robot(tmp_path):
    """The recorder (record --fleet) reads the robots and parameters from the running node."""
    document = yaml.safe_load((REPO / 'config' / 'fleet.yaml').read_text())
    params = document['robodyn_sim']['ros__parameters']
    params['robots'] = ['tb1', 'car1']
    for name in ('tb0', 'tb2', 'car0', 'car2'):
        del params[name]
    file = tmp_path / 'fleet.yaml'
    file.write_text(yaml.safe_dump(document))
    bag = tmp_path / 'live'
    commands = {'tb1': (0.2, 0.8), 'car1': (1.0, 0.6)}
    from nav_msgs.msg import Odometry
    with rosproc.allocate_domain() as lease, rosproc.Probe(lease.domain_id) as probe:
        domain = lease.domain_id
        with rosproc.RosProcess(domain, params_files=[str(file)]) as node:
            for robot in commands:
                probe.wait_for(f'/{robot}/odom', Odometry, timeout=30.0, count=5)
            rec = rosproc.RosProcess(domain, rosproc.exe_path('record'), args=[
                '-o', str(bag), '--fleet',
                '--type', 'cmd_input_applied:=std_msgs/msg/Float64MultiArray',
                '--type', 'odom:=nav_msgs/msg/Odometry'])
            with rec:
                rec.wait_for_output('recording', 30.0)
                pubs = {robot: probe.publisher(f'/{robot}/cmd_vel', Twist)
                        for robot in commands}
                for robot, pub in pubs.items():  # node, and the recorder once it saw pub
                    probe.wait_until(lambda: pub.get_subscription_count() >= 2, 30.0,
                                     f'node and recorder on {robot}/cmd_vel')
                # A writer-side match does not mean the readers matched too (the commands were
                # lost that way under load: nothing moved). Zero commands until each robot's
                # status counts one, then every reader (the recorder's too) acknowledged them.
                from diagnostic_msgs.msg import DiagnosticArray
                diagnostics = probe.subscribe('/diagnostics', DiagnosticArray)

                def accepted(robot):
                    return any(int(rosproc.diagnostic_values(
                        type(d)(status=[st]))['commands accepted']) > 0
                        for d in diagnostics for st in d.status if st.name.endswith(f': {robot}'))
                deadline = time.monotonic() + rosproc.DEADLINE
                while not all(accepted(robot) for robot in commands):
                    assert time.monotonic() < deadline, 'a robot never took a command'
                    for pub in pubs.values():
                        pub.publish(Twist())
                    probe.spin_for(0.05)
                for pub in pubs.values():
                    assert pub.wait_for_all_acked(Duration(seconds=10.0)), 'warm-up not acked'
                for _ in range(30):  # 1.5 s, each robot its own command
                    for robot, (v, w) in commands.items():
                        pubs[robot].publish(_twist(v, w))
                    probe.spin_for(0.05)
                probe.spin_for(0.8)  # the robots time out and stop
                assert rec.stop(signal.SIGINT, timeout=20.0) == 0, rec.output()
            assert node.stop() == 0
    with BagReader(bag) as reader:
        embedded = reader.custom_data[EMBEDDED_PARAMS_KEY]
        moved = {}
        for robot in commands:
            poses = [reader.decode('nav_msgs/msg/Odometry', d).pose.pose.position
                     for _, _, d in reader.messages([f'/{robot}/odom'])]
            moved[robot] = math.hypot(poses[-1].x - poses[0].x, poses[-1].y - poses[0].y)
        assert '/tb1/cmd_vel' in reader.topics and '/tf' in reader.topics
    assert 'read by record --fleet' in embedded
    node_params = yaml.safe_load(embedded)['robodyn_sim']['ros__parameters']
    assert node_params['robots'] == ['tb1', 'car1']
    assert node_params['car1.model'] == 'bicycle' and 'tb1.model' not in node_params
    assert moved['tb1'] > 0.2 and moved['car1'] > 1.0, moved
    run = _cli('regress', bag)
    assert run.returncode == 0, run.stdout + run.stderr
    for robot in commands:
        assert f'== robot {robot}: PASS' in run.stdout
    assert 'cmd_input_applied: exact' in run.stdout and 'embedded in the bag' in run.stdout
    assert 'fleet: 2 robot(s), all passed' in run.stdout


def _twist(v, w):
    msg = Twist()
    msg.linear.x = v
    msg.angular.z = w
    return msg


def test_a_namespaced_fleet_bag_each_robot_on_its_closed_form_arc(tmp_path):
    """A fleet node under /sim: each robot's /sim/NAME/... topics, its own model parameters."""
    from closed_forms import arc
    from robodyn_ros.bag.synthetic import robot_messages, write_messages
    t0, dt_ns = 1_700_000_000_000_000_000, 20_000_000
    robots = {'r1': (0.5, 0.4, (0.0, 0.0, 0.0)), 'r2': (0.3, -0.2, (1.0, 2.0, 0.5))}
    events, types = [], {}
    for name, (v, w, start) in robots.items():
        odom = [(t0 + k * dt_ns, *arc(start, v, w, k * dt_ns * 1e-9), v, w)
                for k in range(1, 201)]
        more, kinds = robot_messages(robot=f'sim/{name}', odom=odom,
                                     cmd_vel_applied=[(r[0], v, w, v, w) for r in odom])
        events += more
        types.update(kinds)
    write_messages(tmp_path / 'ns', events, types)
    params = tmp_path / 'fleet.yaml'
    params.write_text('robodyn_sim:\n  ros__parameters:\n    robots: [r1, r2]\n'
                      '    model: unicycle\n    r2:\n      model: diff_drive\n')
    run = _cli('regress', tmp_path / 'ns', '--params-file', params)
    # r2 runs diff_drive here, whose applied input (wheel speeds) is not (v, w): it fails.
    assert run.returncode == 1, run.stdout + run.stderr
    assert '== robot r1: PASS' in run.stdout and '== robot r2: FAIL' in run.stdout
    assert 'robot r1: /sim/r1/cmd_vel_applied through unicycle' in run.stdout
    params.write_text('robodyn_sim:\n  ros__parameters:\n    robots: [r1, r2]\n'
                      '    model: unicycle\n')
    run = _cli('regress', tmp_path / 'ns', '--params-file', params)
    assert run.returncode == 0, run.stdout + run.stderr
    assert 'fleet: 2 robot(s), all passed' in run.stdout
    assert 'cmd_vel_applied: exact' in run.stdout
    odometry = _cli('regress', tmp_path / 'ns', '--params-file', params, '--odometry-only')
    assert odometry.returncode == 0, odometry.stdout + odometry.stderr
    assert odometry.stdout.count('odometry only: the body twist of /sim/r') == 2
    # A robot the parameters list but the bag does not hold: one line, exit 2.
    params.write_text('robodyn_sim:\n  ros__parameters:\n    robots: [r1, r3]\n')
    bad = _cli('regress', tmp_path / 'ns', '--params-file', params)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1, bad.stderr
    assert "robot 'r3' has no odometry" in bad.stderr
    assert 'odometry topics in the bag: /sim/r1/odom, /sim/r2/odom' in bad.stderr


def test_record_resolves_relative_topics_in_the_namespace(capsys):
    """``--namespace`` / ``--fleet /NS/NODE``: a namespaced fleet node's topics (live: joint)."""
    assert record.fleet_topics(['a', 'b'], None, '/sim')[:2] == ['/sim/a/cmd_vel',
                                                                 '/sim/a/cmd_vel_applied']
    assert record.fleet_topics(['a'], ['odom', '/tf'], '/sim') == ['/sim/a/odom', '/tf']
    assert record.fleet_topics(['a', 'b'], None, '/sim')[-3:] == ['/tf', '/tf_static',
                                                                  '/sim/map']
    assert record._parse_hints(['odom:=nav_msgs/msg/Odometry'], ['/sim/a/odom'], ['a'],
                               '/sim') == {'/sim/a/odom': 'nav_msgs/msg/Odometry'}
    assert record.parse_namespace('sim/') == '/sim' and record.parse_namespace('/') == ''
    assert record.fleet_node('robodyn_sim', '/sim') == ('/sim/robodyn_sim', '/sim')
    assert record.fleet_node('/sim/robodyn_sim', '') == ('/sim/robodyn_sim', '/sim')
    assert record.fleet_node('/robodyn_sim', '') == ('/robodyn_sim', '')
    assert record._quiet('/sim/a/scan', '/sim') and record._quiet('/sim/map', '/sim')
    assert not record._quiet('/sim/a/odom', '/sim')
    for argv, says in ((['--namespace', '/1x'], "--namespace '/1x' is not a valid ROS "
                        'namespace'),
                       (['--fleet', '/sim/robodyn_sim', '--namespace', '/other'],
                        'is in namespace /sim, --namespace says /other')):
        assert record.main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith('record: error: ') and says in err and '\n' not in err


# The golden head-on bag (tools/record_golden.sh fleet_head_on): config/fleet.yaml's burgers
# tb0 at x = 0 and tb1 at x = 1 m facing it, each driven at 0.2 m/s straight at the other;
# their 0.105 m footprints stop them, and every step after that is refused by the node.
HEAD_ON = REPO / 'test' / 'data' / 'fleet_head_on'
HEAD_ON_R, HEAD_ON_V, HEAD_ON_DT = 0.105, 0.2, 0.02  # [m], [m/s], [s] (50 Hz)


def _head_on_truth():
    """Read the bag with rosbags alone: each robot's refused steps and final x (no replay)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import get_typestore, Stores
    store = get_typestore(Stores.ROS2_JAZZY)
    refused, final = {}, {}
    with AnyReader([HEAD_ON], default_typestore=store) as reader:
        for robot in ('tb0', 'tb1'):
            rows = {}
            for topic in ('odom', 'cmd_input_applied'):
                conns = [c for c in reader.connections if c.topic == f'/{robot}/{topic}']
                rows[topic] = [reader.deserialize(raw, c.msgtype)
                               for c, _, raw in reader.messages(connections=conns)]
            x = [m.pose.pose.position.x for m in rows['odom']]
            # cmd_input_applied: [stamp_sec, stamp_nanosec, reset_epoch, omega_r, omega_l],
            # one per odometry, the input of the step that ended at that odometry's stamp.
            assert [m.header.stamp.sec for m in rows['odom']] == \
                [int(a.data[0]) for a in rows['cmd_input_applied']]
            wheels = [tuple(a.data[3:]) for a in rows['cmd_input_applied']]
            refused[robot] = sum(1 for k in range(1, len(x))
                                 if x[k] == x[k - 1] and wheels[k] != (0.0, 0.0))
            final[robot] = x[-1]
    return refused, final


def test_fleet_golden_head_on_bag_replays_its_refusals_exactly():
    refused, final = _head_on_truth()
    assert min(refused.values()) > 50  # they pushed against each other for over a second
    gap = final['tb1'] - final['tb0']  # stopped at the first step that would overlap
    assert 2 * HEAD_ON_R <= gap < 2 * HEAD_ON_R + 2 * HEAD_ON_V * HEAD_ON_DT
    for command in ((), ('--command', 'cmd_vel')):  # applied inputs, then the raw commands
        run = _cli('regress', HEAD_ON, *command)
        assert run.returncode == 0, run.stdout + run.stderr
        assert 'robots tb0, tb1 replayed together' in run.stderr
        blocks = dict(b.split(':', 1) for b in run.stdout.split('== robot ')[1:])
        for robot, count in refused.items():
            assert blocks[robot].startswith(' PASS')
            assert f'collisions: {count} step(s) not taken' in blocks[robot]
            assert 'max position error: 0.000e+00 m' in blocks[robot]
    alone = _cli('regress', HEAD_ON, '--alone')  # each drives its refused steps on
    assert alone.returncode == 1, alone.stdout + alone.stderr
    blocks = dict(b.split(':', 1) for b in alone.stdout.split('== robot ')[1:])
    for robot, count in refused.items():
        assert blocks[robot].startswith(' FAIL')
        error = count * HEAD_ON_V * HEAD_ON_DT
        assert f'max position error: {error:.3e} m' in blocks[robot], blocks[robot]
