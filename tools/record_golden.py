"""
Re-record the golden bags of test/data from real sim_node runs (run via record_golden.sh).

For each case: write the effective parameter file (a config/ file plus overrides), start the
project's ``record`` (types given, so it is subscribed before the node exists; the parameter
file is embedded in the bag), start ``sim_node`` with that file, run ``drive`` with the case's
profile until it ends, give the node time to time out and stop, end the recorder with SIGINT,
then check the bag with ``regress`` (cmd_input_applied exact, raw commands within the
quantisation bound). A fleet case runs config/fleet.yaml with some of its robots, records
every robot's topics (the parameter file lists the robots) and drives each robot on its own
``NAME/cmd_vel``; regress checks every robot. Every process runs on its own ROS domain
(test/rosproc.py leases).

    tools/record_golden.sh [CASE ...]      # default: all cases
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import time

import yaml

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / 'test'))
rosproc = importlib.import_module('rosproc')  # the shared DDS helper lives beside the tests

DATA = REPO / 'test' / 'data'
TWIST = 'geometry_msgs/msg/Twist'
WHEELS = 'std_msgs/msg/Float64MultiArray'
ACKERMANN = 'ackermann_msgs/msg/AckermannDriveStamped'
#: The command topic of each command type (the node's intake and drive's default topic).
COMMAND_TOPICS = {TWIST: 'cmd_vel', WHEELS: 'wheel_speeds', ACKERMANN: 'ackermann_cmd'}

# name: (config, parameter overrides, command topic type, drive arguments)
CASES: dict[str, tuple[str, dict, str, list[str]]] = {
    'diff_drive_figure_eight': (
        'diff_drive.yaml',
        {'process_noise_std': [0.002, 0.002, 0.004], 'noise_seed': 7},
        TWIST,
        ['--profile', 'figure-eight', '--linear', '0.2', '--radius', '0.2', '--rate', '20',
         '--duration', '12.6']),
    'bicycle_circle': (
        'bicycle.yaml', {}, TWIST,
        ['--profile', 'circle', '--linear', '1.5', '--radius', '1.2', '--rate', '20',
         '--duration', '5.1']),
    'bicycle_slalom': (
        'bicycle.yaml', {}, TWIST,
        ['--profile', 'slalom', '--linear', '1.0', '--angular', '1.2', '--period', '2.0',
         '--rate', '20', '--duration', '6.0']),
    'unicycle_limits': (
        'unicycle.yaml', {}, TWIST,
        ['--profile', 'ramp', '--linear', '1.2', '--angular', '-1.6', '--ramp-time', '3.0',
         '--rate', '20', '--duration', '6.0']),
    'diff_drive_wheel_speeds': (
        'diff_drive.yaml', {}, WHEELS,
        ['--type', 'wheels', '--file', str(DATA / 'wheel_speeds.txt'), '--rate', '20']),
    'bicycle_ackermann': (
        'bicycle.yaml', {'command_type': 'ackermann'}, ACKERMANN,
        ['--type', 'ackermann', '--profile', 'slalom', '--linear', '1.2', '--angular', '0.35',
         '--period', '2.0', '--rate', '20', '--duration', '5.0']),
}

# A fleet in one node: name: (config, the robots kept and each one's drive arguments, per-robot
# overrides). The node runs config/fleet.yaml with only these robots; each is driven on its own
# NAME/cmd_vel.
FLEET_CASES: dict[str, tuple[str, dict[str, list[str]], dict[str, dict]]] = {
    'fleet_mixed': (
        'fleet.yaml', {
            'tb0': ['--profile', 'figure-eight', '--linear', '0.2', '--radius', '0.25',
                    '--rate', '20', '--duration', '8.0'],
            'car0': ['--profile', 'slalom', '--linear', '1.0', '--angular', '1.2',
                     '--period', '2.0', '--rate', '20', '--duration', '6.0'],
        }, {}),
    # Two burgers 1 m apart, face to face, both driven straight at each other: their
    # footprints (0.105 m) stop them 0.21 m apart, and every further step is refused.
    'fleet_head_on': (
        'fleet.yaml', {
            'tb0': ['--profile', 'constant', '--linear', '0.2', '--angular', '0', '--rate', '20',
                    '--duration', '4.0'],
            'tb1': ['--profile', 'constant', '--linear', '0.2', '--angular', '0', '--rate', '20',
                    '--duration', '4.0'],
        }, {'tb1': {'initial_pose': {'x': 1.0, 'y': 0.0, 'yaw': 3.141592653589793}}}),
}


def _wait_for(proc: object, text: str, timeout: float) -> None:
    end = time.monotonic() + timeout
    while text not in proc.output():
        if proc.returncode is not None or time.monotonic() > end:
            raise RuntimeError(f'{proc.cmd[0]} did not print {text!r}:\n{proc.output()}')
        time.sleep(0.05)


def record_case(name: str, tmp: Path) -> None:
    """Record one golden bag and check it with regress."""
    if name in FLEET_CASES:
        config, drives, overrides = FLEET_CASES[name]
        document = yaml.safe_load((REPO / 'config' / config).read_text())
        params_in = document['robodyn_sim']['ros__parameters']
        params_in['robots'] = list(drives)
        for robot in [k for k, v in params_in.items() if isinstance(v, dict)]:
            if robot not in drives and robot not in ('linear', 'angular', 'initial_pose'):
                del params_in[robot]  # the robots of the file that this case leaves out
        for robot, values in overrides.items():
            params_in[robot].update(values)
        header = (f'# Parameters of golden bag {name}: config/{config}, robots {list(drives)}'
                  + (f' with {overrides}' if overrides else '') + '\n')
        cmd_type = TWIST
        runs = [(f'{robot}/cmd_vel', args) for robot, args in drives.items()]
        robots = list(drives)
    else:
        config, overrides, cmd_type, drive_args = CASES[name]
        document = yaml.safe_load((REPO / 'config' / config).read_text())
        document['robodyn_sim']['ros__parameters'].update(overrides)
        header = (f'# Parameters of golden bag {name}: config/{config}'
                  + (f' with {overrides}' if overrides else '') + '\n')
        runs = [(None, drive_args)]
        robots = []
    params = tmp / f'{name}.yaml'
    params.write_text(header + yaml.safe_dump(document, sort_keys=False))
    command_topic = COMMAND_TOPICS[cmd_type]
    topics = [command_topic, 'cmd_vel_applied', 'cmd_input_applied', 'odom']
    types = {command_topic: cmd_type, 'cmd_vel_applied': 'geometry_msgs/msg/TwistStamped',
             'cmd_input_applied': 'std_msgs/msg/Float64MultiArray',
             'odom': 'nav_msgs/msg/Odometry'}
    bag = DATA / name
    with rosproc.allocate_domain() as lease:
        domain = lease.domain_id
        # A fleet's parameter file lists its robots: record takes each robot's topics.
        rec_args = ['-o', str(bag), '--overwrite', '--compress', '--params-file', str(params),
                    *topics]
        for topic, msgtype in types.items():
            rec_args += ['--type', f'{topic}:={msgtype}']
        with rosproc.RosProcess(domain, rosproc.exe_path('record'), args=rec_args) as rec:
            _wait_for(rec, 'recording', 30.0)
            with rosproc.RosProcess(domain, params_files=[str(params)]) as node:
                _wait_for_graph(domain, [f'/{r}/odom' if r else '/odom' for r in robots or ['']])
                with contextlib.ExitStack() as stack:
                    drivers = [stack.enter_context(rosproc.RosProcess(
                        domain, rosproc.exe_path('drive'),
                        args=[*args, *(['--topic', topic] if topic else []),
                              '--wait-subscribers', '30', '--min-subscribers', '2']))
                        for topic, args in runs]
                    for drive in drivers:
                        code = drive.wait(120.0)
                        if code != 0:
                            raise RuntimeError(f'drive failed ({code}):\n{drive.output()}')
                time.sleep(1.0)  # the node times out and stops; the recorder sees it
                code = rec.stop(signal.SIGINT, timeout=20.0)
                if code != 0:
                    raise RuntimeError(f'record failed ({code}):\n{rec.output()}')
                print(rec.output().strip().splitlines()[-1])
                node.stop()
    for robot in robots or ['']:
        _check_start(bag, f'/{robot}/' if robot else '/', command_topic)
    for command in ('cmd_input_applied', command_topic):
        run = subprocess.run([sys.executable, '-m', 'robodyn_ros.cli.regress', str(bag),
                              '--command', command], capture_output=True, text=True)
        print(run.stdout.strip())
        if run.returncode != 0:
            raise RuntimeError(f'regress {command} failed on {bag}:\n{run.stdout}{run.stderr}')


def _wait_for_graph(domain: int, topics: list[str]) -> None:
    """Wait until the node publishes, and the recorder subscribes to, each odometry topic."""
    with rosproc.Probe(domain) as probe:
        probe.wait_until(lambda: all(
            probe.node.get_publishers_info_by_topic(t)
            and any(i.node_name == 'robodyn_record'
                    for i in probe.node.get_subscriptions_info_by_topic(t))
            for t in topics), rosproc.DEADLINE, f'the node and the recorder on {topics}')


class LateStart(RuntimeError):
    """The recording's odometry starts after the first command (a slow DDS match)."""


def _check_start(bag: Path, prefix: str, command_topic: str) -> None:
    """Refuse a bag whose odometry starts after its first command (the run's start is lost)."""
    from robodyn_ros.bag import BagReader
    odom, command = prefix + 'odom', prefix + command_topic
    with BagReader(bag) as reader:
        first = {name: next((t for _, t, _ in reader.messages([name])), None)
                 for name in (odom, command)}
    if first[odom] is None or first[command] is None or first[odom] > first[command]:
        raise LateStart(f'{bag}: {odom} recorded from {first[odom]}, after the first command '
                        f'({first[command]})')


def main() -> int:
    """Record the chosen cases (default: all)."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('cases', nargs='*', choices=[[]] + list(CASES) + list(FLEET_CASES),
                        default=[])
    cases = parser.parse_args().cases or list(CASES) + list(FLEET_CASES)
    with tempfile.TemporaryDirectory(prefix='robodyn-golden-') as tmp:
        for name in cases:
            for attempt in range(1, 4):
                print(f'== {name}' + (f' (attempt {attempt})' if attempt > 1 else ''))
                try:
                    record_case(name, Path(tmp))
                    break
                except LateStart as err:  # a loaded machine: the recorder matched odom late
                    print(err)
            else:
                raise RuntimeError(f'{name}: the recording started late three times')
    total = sum(f.stat().st_size for f in DATA.rglob('*') if f.is_file())
    print(f'test/data: {total / 1024:.0f} KiB in total')
    return 0


if __name__ == '__main__':
    sys.exit(main())
