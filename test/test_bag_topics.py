"""
Which topics a replay reads: one robot of a fleet bag, and the applied input's layout.

Synthetic bags (no DDS) whose odometry the test computes from the closed-form arc of a
constant twist. A fleet bag holds several robots under ``/<name>/``; loading with ``robot``
must read that robot's topics only. A ``cmd_vel_applied`` in the new node's layout (the body
twist only) must not replay as a zero input.
"""

from pathlib import Path
import subprocess
import sys
from types import SimpleNamespace

from closed_forms import arc
import numpy as np
import pytest
from robodyn_ros.bag import BagFormatError, BagReader, TopicNotFoundError
from robodyn_ros.bag.compare import compare
from robodyn_ros.bag.reader import TopicInfo
from robodyn_ros.bag.recording import load_odometry, load_recording
from robodyn_ros.bag.replay import replay
from robodyn_ros.bag.synthetic import robot_messages, write_bag, write_messages
from robodyn_ros.bag.topics import find, ODOMETRY, relative_name, topic_name
from robodyn_ros.cli.common import fleet_robots
from robodyn_ros.core import RobotSpec

REPO = Path(__file__).resolve().parent.parent
T0 = 1_700_000_000_000_000_000  # [ns]
DT_NS = 20_000_000  # 50 Hz
DT = DT_NS * 1e-9
ORIGIN = (0.0, 0.0, 0.0)
UNICYCLE = RobotSpec(model='unicycle')


def _circle(v, w, n, start=ORIGIN):
    """Odometry rows of a unicycle driving (v, w) from ``start`` at the node's ticks."""
    return [(T0 + k * DT_NS, *arc(start, v, w, k * DT), v, w) for k in range(1, n + 1)]


def _load(bag, **kwargs):
    with BagReader(bag) as reader:
        return load_recording(reader, model='unicycle', **kwargs)


def test_topic_names_of_a_robot():
    assert topic_name('odom') == 'odom'
    assert topic_name('odom', 'r1') == 'r1/odom'
    assert topic_name('odom', '/r1/') == 'r1/odom'
    assert topic_name('/odom', 'r1') == '/odom'  # absolute: as it is
    assert relative_name('/r1/cmd_vel', 'r1') == 'cmd_vel'
    assert relative_name('/r2/cmd_vel', 'r1') == 'r2/cmd_vel'
    assert relative_name('/cmd_vel') == 'cmd_vel'


def test_a_topic_is_found_in_either_slash_form_that_holds_messages():
    """
    ``find``: the name as given, else its other slash form, whichever holds messages.

    The CLI's one-robot check (``fleet_robots``) asks ``find`` too: a bag whose odometry is
    recorded as ``odom`` (no leading slash) is a one-robot bag for ``--odom /odom`` as well.
    """
    def reader(**counts):
        return SimpleNamespace(topics={name.replace('_', '/'): TopicInfo(
            name.replace('_', '/'), ODOMETRY, count, 'cdr', (), '') for name, count in
            counts.items()})

    def found(bag, name):
        info = find(bag, name)
        return info.name if info is not None else None

    slashed, bare, both, empty = reader(_odom=3), reader(odom=3), reader(_odom=0, odom=3), \
        reader(_odom=0)
    for name in ('odom', '/odom'):
        assert found(slashed, name) == '/odom'
        assert found(bare, name) == 'odom'
        assert found(both, name) == 'odom'  # the empty form is passed over
        assert found(empty, name) is None
        for bag in (slashed, bare, both):  # the one robot's odometry: not a fleet
            assert fleet_robots(bag, SimpleNamespace(robots=[], odom=name), []) is None
    assert found(reader(_r1_odom=3), 'odom') is None
    assert found(reader(_r1_odom=3), 'r1/odom') == '/r1/odom'


def test_each_robot_of_a_fleet_bag_replays_its_own_topics(tmp_path):
    robots = {'r1': (0.5, 0.4, ORIGIN), 'r2': (0.3, -0.2, (1.0, 2.0, 0.5))}
    events, types = [], {}
    for name, (v, w, start) in robots.items():
        odom = _circle(v, w, 200, start)
        more, kinds = robot_messages(
            robot=name, odom=odom, cmd_vel_applied=[(r[0], v, w, v, w) for r in odom],
            cmd_vel=[(T0 + DT_NS // 2, v, w)])
        events += more
        types.update(kinds)
    write_messages(tmp_path / 'fleet', events, types)
    for name, (v, w, start) in robots.items():
        rec = _load(tmp_path / 'fleet', robot=name)
        assert (rec.command_topic, rec.odom_topic) == (f'/{name}/cmd_vel_applied',
                                                       f'/{name}/odom')
        assert rec.robot == name and rec.notes == []
        result = replay(rec, UNICYCLE)
        expected = np.array([arc(start, v, w, k * DT) for k in range(2, 201)])
        assert np.max(np.abs(result.pose[:, :2] - expected[:, :2])) <= 1e-9
        assert compare(result).max_position_error <= 1e-9
        raw = _load(tmp_path / 'fleet', robot=name, command_topic='cmd_vel')
        assert raw.command_topic == f'/{name}/cmd_vel' and raw.command_kind == 'twist'
        with BagReader(tmp_path / 'fleet') as reader:
            odom = load_odometry(reader, robot=name)
        assert odom.odom_topic == f'/{name}/odom' and len(odom.odom_ns) == 200
    with pytest.raises(TopicNotFoundError,
                       match='no messages on any command topic .r3/cmd_input_applied'):
        _load(tmp_path / 'fleet', robot='r3')
    with pytest.raises(TopicNotFoundError, match='several Twist topics: /r1/cmd_vel, /r2/'):
        _load(tmp_path / 'fleet')  # no robot named: the fleet's topics are ambiguous


def _new_layout_bag(path, v, w, n, cmd_vel=True):
    """Write a bag of the node since cmd_input_applied, recorded without that topic."""
    odom = _circle(v, w, n)
    write_bag(path, odom=odom, cmd_vel_applied=[(r[0], v, w, 0.0, 0.0) for r in odom],
              cmd_vel=[(T0 - DT_NS // 2, v, w)] if cmd_vel else ())
    return odom


def test_body_twist_only_cmd_vel_applied_is_refused_naming_the_missing_topic(tmp_path):
    _new_layout_bag(tmp_path / 'b', 0.5, 0.4, 100)
    for command in (None, 'cmd_vel_applied'):
        with pytest.raises(BagFormatError, match='the applied input is on cmd_input_applied, '
                                                 'which the bag lacks'):
            _load(tmp_path / 'b', command_topic=command)
    run = subprocess.run([sys.executable, '-m', 'robodyn_ros.cli.regress', str(tmp_path / 'b'),
                          '-p', 'model:=unicycle'], capture_output=True, text=True,
                         timeout=120, cwd=REPO)
    assert run.returncode == 2 and run.stdout == ''
    assert run.stderr.count('\n') == 1 and 'cmd_input_applied' in run.stderr
    assert '--command cmd_vel' in run.stderr


def test_raw_commands_beside_a_body_twist_only_cmd_vel_applied_replay(tmp_path):
    """The body twist is not taken for the start input: a note, and the raw replay runs."""
    v, w, n = 0.5, 0.4, 100
    odom = _new_layout_bag(tmp_path / 'b', v, w, n)
    rec = _load(tmp_path / 'b', command_topic='cmd_vel', timeout=10.0)
    assert rec.applied is None
    assert any('holds the body twist only' in note for note in rec.notes)
    result = replay(rec, RobotSpec(model='unicycle', cmd_vel_timeout=10.0))
    expected = np.array([row[1:3] for row in odom[1:]])
    assert np.max(np.abs(result.pose[:, :2] - expected)) <= 1e-9


def test_old_layout_at_rest_is_not_refused(tmp_path):
    """Both layouts read all zeros at rest: replaying zero is right, nothing to refuse."""
    odom = [(T0 + k * DT_NS, 1.0, 2.0, 0.3, 0.0, 0.0) for k in range(1, 51)]
    at_rest = [(r[0], 0.0, 0.0, 0.0, 0.0) for r in odom]
    write_bag(tmp_path / 'b', odom=odom, cmd_vel_applied=at_rest)
    result = replay(_load(tmp_path / 'b'), UNICYCLE)
    assert np.max(np.abs(result.pose - [1.0, 2.0, 0.3])) <= 1e-12
