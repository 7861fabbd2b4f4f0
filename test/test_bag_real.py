"""
Bags from real robots: recorded spacing, gaps, other clocks, odometry only, teleop topics.

Every bag is made here with the project's writer, shaped like what real robots record
(odometry every ~36 ms with jitter and a 1.76 s gap, a sim-time odometry recorded by a
wall-clock recorder, odometry with no command, a lone Twist topic under a namespace), and
every expectation is a closed form written in the test (``closed_forms.arc``).
"""

from pathlib import Path
import random
import subprocess
import sys

from closed_forms import arc
import numpy as np
import pytest
from robodyn_ros.bag import BagReader, BagWriter, TopicNotFoundError
from robodyn_ros.bag.compare import compare, FLOOR, PATH_SHARE, quantisation_tolerance
from robodyn_ros.bag.errors import ReplayError
from robodyn_ros.bag.qos import RELIABLE_10
from robodyn_ros.bag.recording import load_odometry, load_recording, odometry_spec
from robodyn_ros.bag.replay import replay
from robodyn_ros.bag.spacing import GAP_PERIODS
from robodyn_ros.bag.synthetic import odometry_message, twist_message
from robodyn_ros.bag.topics import TWIST
from robodyn_ros.bag.typestore import serialize
from robodyn_ros.cli.common import EMBEDDED_PARAMS_KEY, load_spec
from robodyn_ros.core import RobotSpec

REPO = Path(__file__).resolve().parent.parent
T0 = 1_700_000_000_000_000_000  # [ns]
ODOM = 'nav_msgs/msg/Odometry'
SIM0 = 928_000_000_000  # [ns] a sim clock's stamps (928 s)
WALL = 1_780_000_000_000_000_000  # [ns] the recorder's wall clock (1.78e9 s)


def jittered_stamps(seed: int, n: int, mean_ns: int, gap_at: int | None = None,
                    gap_ns: int = 1_760_000_000, start: int = T0) -> list[int]:
    """Stamps every ``mean_ns`` +-20 %, with one gap of ``gap_ns`` before message ``gap_at``."""
    rng = random.Random(seed)
    stamps = [start]
    for k in range(1, n):
        step = gap_ns if k == gap_at else int(mean_ns * rng.uniform(0.8, 1.2))
        stamps.append(stamps[-1] + step)
    return stamps


def write(path: Path, *, odom=(), twists=(), topic='/cmd_vel') -> None:
    """Write odom rows ``(receive, stamp, x, y, yaw, v, w)`` and Twists ``(receive, v, w)``."""
    events = [(r, '/odom', serialize(odometry_message(s, x, y, yaw, v, w), ODOM))
              for r, s, x, y, yaw, v, w in odom]
    events += [(r, topic, serialize(twist_message(v, w), TWIST)) for r, v, w in twists]
    events.sort(key=lambda e: e[0])
    with BagWriter(path) as writer:
        for name, msgtype in sorted({(e[1], ODOM if e[1] == '/odom' else TWIST)
                                     for e in events}):
            writer.add_topic(name, msgtype, qos=[RELIABLE_10])
        for receive, name, data in events:
            writer.write(name, receive, data)


def arc_odom(stamps, v, w, receive_offset=0):
    """Odometry of a constant (v, w) arc from the origin at the given stamps."""
    return [(s + receive_offset, s, *arc((0.0, 0.0, 0.0), v, w, (s - stamps[0]) * 1e-9), v, w)
            for s in stamps]


def substep(stamps, i):
    """Return the sub-step length [s] of the interval into message i (ceil(T / 20 ms) parts)."""
    interval = stamps[i] - stamps[i - 1]
    return interval * 1e-9 / -(-interval // 20_000_000)


def _run(*args):
    return subprocess.run([sys.executable, '-m', *map(str, args)], capture_output=True,
                          text=True, cwd=REPO, timeout=120)


def _replay(bag, spec, command=None):
    with BagReader(bag) as reader:
        rec = load_recording(reader, command_topic=command, timeout=spec.cmd_vel_timeout,
                             model=spec.model)
    return replay(rec, spec)


def test_replay_steps_by_the_recorded_stamps_through_a_gap(tmp_path):
    """Nav2-like odometry (36 ms +-20 %, one 1.76 s gap): the arc, not a 50 Hz assumption."""
    v, w = 0.6, 0.25
    stamps = jittered_stamps(1, 400, 36_000_000, gap_at=200)
    commands = [(T0 - 5_000_000 + i * 100_000_000, v, w)
                for i in range(int((stamps[-1] - T0) / 1e8) + 2)]  # 10 Hz, through the gap
    write(tmp_path / 'nav2', odom=arc_odom(stamps, v, w), twists=commands)
    result = _replay(tmp_path / 'nav2', RobotSpec(model='unicycle'))
    expected = np.array([arc((0.0, 0.0, 0.0), v, w, (s - T0) * 1e-9) for s in stamps[1:]])
    assert np.max(np.hypot(*(result.pose[:, :2] - expected[:, :2]).T)) <= 1e-9
    spacing = result.spacing
    assert spacing.gaps == 1 and spacing.longest == pytest.approx(1.76)
    # Every interval in ceil(interval / 20 ms) equal sub-steps: the gap in 88.
    assert spacing.steps == sum(-(-(b - a) // 20_000_000) for a, b in zip(stamps, stamps[1:]))
    assert spacing.intervals == 399
    assert 'gap' in spacing.line() and f'over {GAP_PERIODS} periods' in spacing.line()
    comparison = compare(result)
    assert comparison.passed and comparison.max_position_error <= 1e-9


def test_raw_command_bound_counts_the_recorded_spacing(tmp_path):
    """A change of v entering on a 43 ms step is bounded by |dv| 43 ms, not |dv| 20 ms."""
    stamps = jittered_stamps(2, 120, 36_000_000)
    change = stamps[60] - 1_000_000  # received 1 ms before the tick that takes it
    twists = [(T0 - 5_000_000, 0.5, 0.0), (change, 1.5, 0.0)]
    odom = [(s, s, 0.0, 0.0, 0.0, 0.0, 0.0) for s in stamps]  # the recorded pose is ignored
    write(tmp_path / 'b', odom=odom, twists=twists)
    result = _replay(tmp_path / 'b', RobotSpec(model='unicycle', cmd_vel_timeout=0.0))
    position, heading = quantisation_tolerance(result)
    # The recorded twist at the start is 0, so the first tick's 0.5 m/s counts too; each
    # change counts with the (sub-)step it entered on: its interval in ceil(T / 20 ms) parts.
    assert position == pytest.approx(0.5 * substep(stamps, 1) + 1.0 * substep(stamps, 60)
                                     + FLOOR, rel=1e-12)
    assert heading == FLOOR


def test_sim_time_odometry_recorded_on_wall_clock_is_aligned(tmp_path):
    """Odometry stamped 928 s on, received at 1.78e9 s: commands aligned, the arc replayed."""
    v, w = 0.4, -0.3
    stamps = [SIM0 + k * 20_000_000 for k in range(300)]
    offset = WALL - SIM0 + 1_000_000  # the recorder's clock ahead, plus 1 ms of latency
    commands = [(stamps[0] + offset - 10_000_000 + i * 100_000_000, v, w) for i in range(61)]
    write(tmp_path / 'sim', odom=arc_odom(stamps, v, w, receive_offset=offset),
          twists=commands)
    result = _replay(tmp_path / 'sim', RobotSpec(model='unicycle'))
    clock = result.recording.clock
    assert clock.aligned and clock.offset == pytest.approx(offset * 1e-9)
    assert result.applied_commands == 60  # the last one arrives after the last tick
    expected = np.array([arc((0.0, 0.0, 0.0), v, w, (s - stamps[0]) * 1e-9) for s in stamps])
    assert np.max(np.hypot(*(result.pose[:, :2] - expected[1:, :2]).T)) <= 1e-9
    run = _run('robodyn_ros.cli.regress', tmp_path / 'sim', '-p', 'model:=unicycle')
    assert run.returncode == 0, run.stdout + run.stderr
    assert 'clocks: the odometry is stamped in another clock' in run.stdout
    assert '61 commands, 60 applied' in run.stdout


def test_clocks_the_bag_does_not_relate_are_refused(tmp_path):
    stamps = [SIM0 + k * 20_000_000 for k in range(100)]
    write(tmp_path / 'b', odom=arc_odom(stamps, 0.1, 0.0, receive_offset=WALL - SIM0),
          twists=[(5_000_000_000 + i * 100_000_000, 0.1, 0.0) for i in range(10)])
    run = _run('robodyn_ros.cli.regress', tmp_path / 'b', '-p', 'model:=unicycle')
    assert run.returncode == 2 and run.stderr.count('\n') == 1, run.stderr
    assert 'clocks differ' in run.stderr and 'outside the receive window' in run.stderr


def test_commands_none_of_which_applies_are_not_reported_replayed(tmp_path):
    stamps = [T0 + k * 20_000_000 for k in range(100)]
    late = stamps[-1] + 500_000_000  # every command after the last tick, one clock
    write(tmp_path / 'b', odom=arc_odom(stamps, 0.0, 0.0),
          twists=[(late + i * 100_000_000, 0.3, 0.0) for i in range(5)])
    run = _run('robodyn_ros.cli.regress', tmp_path / 'b', '-p', 'model:=unicycle')
    assert run.returncode == 2 and run.stdout == ''
    assert 'none of the 5 commands on /cmd_vel was applied' in run.stderr


def test_odometry_only_checks_a_recording_against_its_own_twist(tmp_path):
    """No command topic: the odometry's twist through the model, bound per bag."""
    stamps = jittered_stamps(3, 300, 36_000_000, gap_at=150)
    rows, pose = [], (0.0, 0.0, 0.0)
    for k, s in enumerate(stamps):
        v, w = (0.5, 0.2) if k < 100 else (0.8, -0.1)  # one change of twist at message 100
        if k:
            pose = arc(pose, v, w, (s - stamps[k - 1]) * 1e-9)  # driven over the interval
        rows.append((s, s, *pose, v, w))
    write(tmp_path / 'odom_only', odom=rows)
    spec = odometry_spec(RobotSpec(model='unicycle', cmd_vel_timeout=0.5))
    assert spec.cmd_vel_timeout == 0.0 and spec.twist_limits is None
    with BagReader(tmp_path / 'odom_only') as reader:
        rec = load_odometry(reader)
    result = replay(rec, spec)
    comparison = compare(result)
    # Each interval is driven by the twist of the message it ends at: the end rule, exact.
    assert rec.hold_rule == 'end' and comparison.consistency.rule == 'end'
    assert comparison.passed and comparison.max_position_error < 1e-9
    path = np.sum(np.hypot(*np.diff(np.array([r[2:4] for r in rows]), axis=0).T))
    turned = 0.2 * (stamps[99] - stamps[0]) * 1e-9 + 0.1 * (stamps[-1] - stamps[99]) * 1e-9
    assert comparison.tolerance_position == pytest.approx(PATH_SHARE * path, rel=1e-6)
    assert comparison.tolerance_heading == pytest.approx(PATH_SHARE * turned, rel=1e-6)
    assert comparison.consistency.gaps == [pytest.approx(((stamps[149] - stamps[0]) * 1e-9,
                                                          1.76), abs=1e-9)]
    assert 'odometry only' in comparison.tolerance_source
    run = _run('robodyn_ros.cli.regress', tmp_path / 'odom_only', '--odometry-only',
               '-p', 'model:=unicycle')
    assert run.returncode == 0 and 'odometry only' in run.stdout, run.stdout + run.stderr
    plain = _run('robodyn_ros.cli.regress', tmp_path / 'odom_only', '-p', 'model:=unicycle')
    assert plain.returncode == 2 and '--odometry-only' in plain.stderr
    # An odometry whose pose jumps (a teleport the twist does not explain) fails.
    rows[200] = (rows[200][0], rows[200][1], rows[200][2] + 0.5, *rows[200][3:])
    write(tmp_path / 'jump', odom=rows)
    run = _run('robodyn_ros.cli.regress', tmp_path / 'jump', '--odometry-only',
               '-p', 'model:=unicycle')
    assert run.returncode == 1 and 'result: FAIL' in run.stdout


def test_lone_namespaced_twist_topic_is_used_and_said(tmp_path):
    v, w = 0.3, 0.5
    stamps = [T0 + k * 20_000_000 for k in range(100)]
    twists = [(T0 - 5_000_000 + i * 100_000_000, v, w) for i in range(21)]
    write(tmp_path / 'teleop', odom=arc_odom(stamps, v, w), twists=twists,
          topic='/turtle1/cmd_vel')
    run = _run('robodyn_ros.cli.regress', tmp_path / 'teleop', '-p', 'model:=unicycle')
    assert run.returncode == 0, run.stderr
    assert 'replaying its only Twist topic /turtle1/cmd_vel' in run.stderr
    assert '/turtle1/cmd_vel (twist): 21 commands, 20 applied' in run.stdout
    # Two Twist topics: the error names both and the option.
    write(tmp_path / 'two', twists=twists, topic='/robot1/cmd_vel')
    with BagWriter(tmp_path / 'two2') as writer:
        for name in ('/a/cmd_vel', '/b/cmd_vel'):
            writer.add_topic(name, TWIST)
            writer.write(name, T0, serialize(twist_message(v, w), TWIST))
    run = _run('robodyn_ros.cli.replay', tmp_path / 'two2', '-p', 'model:=unicycle')
    assert run.returncode == 2
    assert '/a/cmd_vel, /b/cmd_vel' in run.stderr and '--command' in run.stderr
    with BagReader(tmp_path / 'two2') as reader, pytest.raises(TopicNotFoundError):
        load_recording(reader, require_odom=False)


def test_plot_draws_a_replayed_trajectory_on_its_own(tmp_path):
    twists = [(T0 + i * 100_000_000, 0.3, 0.6) for i in range(11)]
    write(tmp_path / 'cmds', twists=twists)  # commands, no odometry
    run = _run('robodyn_ros.cli.plot', tmp_path / 'cmds', '-p', 'model:=unicycle', '-o',
               tmp_path / 'cmds.png')
    assert run.returncode == 0, run.stderr
    assert (tmp_path / 'cmds.png').read_bytes()[:4] == b'\x89PNG'
    run = _run('robodyn_ros.cli.replay', tmp_path / 'cmds', '-p', 'model:=unicycle', '-o',
               tmp_path / 'out')
    assert run.returncode == 0, run.stderr
    run = _run('robodyn_ros.cli.plot', tmp_path / 'out', '-p', 'model:=unicycle', '-o',
               tmp_path / 'out.png')  # the replay's own output: odometry, no command topic
    assert run.returncode == 0, run.stderr
    assert 'no command topic' in run.stderr and 'wrote' in run.stdout


def test_plot_draws_both_tolerances(tmp_path):
    import matplotlib
    matplotlib.use('Agg')
    from robodyn_ros.cli.plot import draw
    v, w = 0.3, 0.5
    stamps = [T0 + k * 20_000_000 for k in range(100)]
    write(tmp_path / 'b', odom=arc_odom(stamps, v, w),
          twists=[(T0 - 5_000_000 + i * 100_000_000, v, w) for i in range(21)])
    result = _replay(tmp_path / 'b', RobotSpec(model='unicycle'))
    figure = draw(result, 'b')
    comparison = compare(result)
    labels = [text.get_text() for ax in figure.axes for text in
              (ax.get_legend().get_texts() if ax.get_legend() else [])]
    assert f'position tolerance {comparison.tolerance_position:.1e} m' in labels
    assert f'heading tolerance {comparison.tolerance_heading:.1e} rad' in labels


def test_small_cli_items(tmp_path):
    v, w = 0.3, 0.5
    stamps = [T0 + k * 20_000_000 for k in range(100)]
    write(tmp_path / 'b', odom=arc_odom(stamps, v, w),
          twists=[(T0 - 5_000_000 + i * 100_000_000, v, w) for i in range(21)])
    (tmp_path / 'exists').mkdir()
    run = _run('robodyn_ros.cli.replay', tmp_path / 'b', '-p', 'model:=unicycle', '-o',
               tmp_path / 'exists')
    assert run.returncode == 2 and 'exists already' in run.stderr
    assert run.stdout == ''  # refused before replaying
    bent = _run('robodyn_ros.cli.replay', tmp_path / 'b', '-p', 'model:=unicycle',
                '-p', 'angular.z.max_velocity:=0.3')
    assert bent.returncode == 1 and 'result: FAIL' in bent.stdout
    ok = _run('robodyn_ros.cli.regress', tmp_path / 'b', '-p', 'model:=unicycle')
    assert 'parameters from the parameter table defaults, with -p model:=unicycle' in ok.stdout
    write(tmp_path / 'two', odom=arc_odom(stamps[:2], v, w), twists=[(T0 - 1, v, w)])
    one = _run('robodyn_ros.cli.regress', tmp_path / 'two', '-p', 'model:=unicycle')
    assert one.returncode == 2 and '1 tick(s) to compare' in one.stderr
    with BagReader(tmp_path / 'two') as reader:
        rec = load_recording(reader)
    with pytest.raises(ReplayError, match='at least 2'):
        compare(replay(rec, RobotSpec(model='unicycle')))


@pytest.mark.parametrize('name', ['bicycle_circle', 'diff_drive_figure_eight',
                                  'diff_drive_wheel_speeds', 'unicycle_limits'])
def test_golden_recordings_are_consistent_odometry(name):
    """Real sim_node recordings pass the odometry-only check: the end rule, within its bound."""
    bag = REPO / 'test' / 'data' / name
    with BagReader(bag) as reader:
        spec, _ = load_spec(None, (), reader.custom_data[EMBEDDED_PARAMS_KEY])
        rec = load_odometry(reader)
    spec = odometry_spec(spec)
    comparison = compare(replay(rec, spec))
    assert comparison.passed, comparison.lines()
    # sim_node publishes the twist it drove the tick into: the end rule.
    assert rec.hold_rule == 'end'
