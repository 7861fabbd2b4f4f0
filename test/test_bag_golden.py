"""
The regression suite: golden bags recorded from real sim_node runs must replay.

test/data holds bags made by ``tools/record_golden.sh`` (the project's record and drive
against the installed sim_node, parameter file embedded in each bag). Replaying
``cmd_input_applied`` must reproduce the recorded odometry to 1e-9 m (the figure-eight runs
with process noise: same seed); replaying the raw commands must stay within the one-tick
quantisation bound. An independent reader (mcap + mcap-ros2-support) decodes them too.
``legacy_unicycle_limits`` is a bag in the layout before ``cmd_input_applied`` (the applied
input in ``cmd_vel_applied``'s angular.x / angular.y): it must still replay exactly.
"""

from pathlib import Path
import subprocess
import sys

import pytest
from robodyn_ros.bag import BagReader
from robodyn_ros.bag.compare import compare, path_length
from robodyn_ros.bag.recording import load_recording
from robodyn_ros.bag.replay import replay
from robodyn_ros.bag.topics import ACKERMANN
from robodyn_ros.bag.typestore import knows_type, type_hash
from robodyn_ros.cli.common import EMBEDDED_PARAMS_KEY, load_spec
from rosproc import import_optional

DATA = Path(__file__).resolve().parent / 'data'
GOLDEN = {
    # name: (model, raw command topic)
    'diff_drive_figure_eight': ('diff_drive', '/cmd_vel'),
    'bicycle_circle': ('bicycle', '/cmd_vel'),
    'bicycle_slalom': ('bicycle', '/cmd_vel'),
    'unicycle_limits': ('unicycle', '/cmd_vel'),
    'diff_drive_wheel_speeds': ('diff_drive', '/wheel_speeds'),
    'bicycle_ackermann': ('bicycle', '/ackermann_cmd'),  # command_type: ackermann
}
LEGACY = 'legacy_unicycle_limits'  # recorded before cmd_input_applied (kept as it was)
FLEET = 'fleet_mixed'  # a fleet node's bag: two robots (test_bag_fleet.py replays it)
HEAD_ON = 'fleet_head_on'  # two robots whose footprints stop each other (test_bag_fleet.py)


def _replay(name: str, command: str):
    if command == '/ackermann_cmd' and not knows_type(ACKERMANN):
        pytest.skip('ackermann_msgs is not installed, so its messages cannot be decoded '
                    '(./robodyn setup builds it where cmake and a C++ compiler are installed)')
    with BagReader(DATA / name) as reader:
        spec, _ = load_spec(None, (), reader.custom_data[EMBEDDED_PARAMS_KEY])
        rec = load_recording(reader, command_topic=command, timeout=spec.cmd_vel_timeout,
                             wheel_params=spec.params, model=spec.model)
    return spec, replay(rec, spec)


def test_golden_bags_are_small():
    total = sum(f.stat().st_size for f in DATA.rglob('*') if f.is_file())
    # 800 KiB: each bag holds cmd_input_applied besides cmd_vel_applied, and the legacy bag;
    # 200 more for the fleet bag (two robots' topics), 100 for the head-on fleet bag.
    assert total < 1100 * 1024
    assert sorted(p.name for p in DATA.iterdir() if p.is_dir()) == \
        sorted([*GOLDEN, LEGACY, FLEET, HEAD_ON])


@pytest.mark.parametrize('name', sorted(GOLDEN))
def test_applied_replay_is_exact(name):
    spec, result = _replay(name, '/cmd_input_applied')
    assert spec.model == GOLDEN[name][0]
    comparison = compare(result)
    assert comparison.tolerance_source == 'cmd_input_applied: exact'
    assert comparison.ticks > 300
    assert comparison.max_position_error <= 1e-9, comparison.lines()
    assert comparison.max_heading_error <= 1e-9, comparison.lines()
    # The run moved and turned (a replay of a robot at rest would pass trivially).
    assert path_length(result.recorded_pose)[-1] > 1.0
    assert abs(result.recorded_twist[:, 1]).max() > 0.5


def test_noise_seed_matters():
    """The figure-eight ran with process noise: without it the replay must not match."""
    with BagReader(DATA / 'diff_drive_figure_eight') as reader:
        embedded = reader.custom_data[EMBEDDED_PARAMS_KEY]
        spec, _ = load_spec(None, ['process_noise_std:=[]'], embedded)
        rec = load_recording(reader, command_topic='/cmd_input_applied')
    assert not compare(replay(rec, spec)).passed


@pytest.mark.parametrize('name', sorted(GOLDEN))
def test_cmd_vel_applied_is_the_body_twist_only(name):
    """cmd_vel_applied is what its type says; asking to replay it replays the applied input."""
    with BagReader(DATA / name) as reader:
        odom = {(m.header.stamp.sec, m.header.stamp.nanosec): m.twist.twist for m in (
            reader.decode('nav_msgs/msg/Odometry', d) for _, _, d in reader.messages(['/odom']))}
        applied = [reader.decode('geometry_msgs/msg/TwistStamped', d)
                   for _, _, d in reader.messages(['/cmd_vel_applied'])]
        rec = load_recording(reader, command_topic='/cmd_vel_applied')
    matched = [(a.twist, odom[(a.header.stamp.sec, a.header.stamp.nanosec)]) for a in applied
               if (a.header.stamp.sec, a.header.stamp.nanosec) in odom]
    assert len(matched) > 300
    for twist, odom_twist in matched:
        assert (twist.linear.x, twist.linear.y, twist.angular.z) == \
            (odom_twist.linear.x, odom_twist.linear.y, odom_twist.angular.z)
        assert (twist.linear.z, twist.angular.x, twist.angular.y) == (0.0, 0.0, 0.0)
    assert rec.command_topic == '/cmd_input_applied'
    assert any('body twist only' in note for note in rec.notes)


def test_a_bag_in_the_layout_before_cmd_input_applied_still_replays_exactly():
    with BagReader(DATA / LEGACY) as reader:
        assert '/cmd_input_applied' not in reader.topics
        inputs = [reader.decode('geometry_msgs/msg/TwistStamped', d).twist.angular
                  for _, _, d in reader.messages(['/cmd_vel_applied'])]
        spec, _ = load_spec(None, (), reader.custom_data[EMBEDDED_PARAMS_KEY])
        rec = load_recording(reader, timeout=spec.cmd_vel_timeout)
        raw = load_recording(reader, command_topic='/cmd_vel', timeout=spec.cmd_vel_timeout)
    # The old layout: the unicycle's input (v, omega) in angular.x / angular.y.
    assert max(abs(a.x) for a in inputs) > 0.5 and max(abs(a.y) for a in inputs) > 0.5
    assert rec.command_topic == '/cmd_vel_applied' and rec.command_kind == 'applied'
    comparison = compare(replay(rec, spec))
    assert comparison.ticks > 300 and comparison.tolerance_source == 'cmd_vel_applied: exact'
    assert comparison.max_position_error <= 1e-9 and comparison.max_heading_error <= 1e-9
    assert compare(replay(raw, spec)).passed


@pytest.mark.parametrize('name', sorted(GOLDEN))
def test_raw_command_replay_within_quantisation(name):
    _, result = _replay(name, GOLDEN[name][1])
    comparison = compare(result)
    assert comparison.tolerance_source == 'one-tick quantisation bound'
    assert comparison.passed, comparison.lines()


def test_regress_cli_on_the_ackermann_run():
    """The Ackermann golden run regresses through the CLI on its raw commands too."""
    _replay('bicycle_ackermann', '/ackermann_cmd')  # skips without ackermann_msgs
    run = subprocess.run([sys.executable, '-m', 'robodyn_ros.cli.regress',
                          str(DATA / 'bicycle_ackermann'), '--command', 'ackermann_cmd'],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stdout + run.stderr
    assert '/ackermann_cmd through bicycle' in run.stdout
    assert 'result: PASS' in run.stdout and 'one-tick quantisation bound' in run.stdout


@pytest.mark.parametrize('name', sorted(GOLDEN))
def test_bag_contents(name):
    with BagReader(DATA / name) as reader:
        assert reader.storage == 'mcap' and reader.metadata_version == 9
        odom = reader.topic('/odom', ['nav_msgs/msg/Odometry'])
        assert odom.type_hash == type_hash('nav_msgs/msg/Odometry')
        # Offered QoS as discovered (DDS does not propagate history and depth: rosbag2 records
        # 'unknown' / 0 for them too).
        assert len(odom.qos) == 1 and odom.qos[0].reliability == 'reliable'
        assert odom.qos[0].durability == 'volatile'
        ours = [reader.decode(odom.msgtype, d) for _, _, d in reader.messages(['/odom'])]
    mcap_file = next((DATA / name).glob('*.mcap'))
    reader2 = import_optional('mcap_ros2.reader', 'mcap-ros2-support')
    theirs = [m.ros_msg for m in reader2.read_ros2_messages(str(mcap_file), topics=['/odom'])]
    assert len(theirs) == len(ours) == odom.message_count
    for a, b in zip(ours, theirs):
        assert (a.header.stamp.sec, a.header.stamp.nanosec) == \
            (b.header.stamp.sec, b.header.stamp.nanosec)
        assert a.pose.pose.position.x == b.pose.pose.position.x
        assert a.pose.pose.orientation.z == b.pose.pose.orientation.z
        assert a.twist.twist.linear.x == b.twist.twist.linear.x
        assert a.child_frame_id == b.child_frame_id
