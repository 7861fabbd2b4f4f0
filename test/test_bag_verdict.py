"""
Regression verdicts on bags made here: each fault fails in the mode that can see it.

Odometries are integrated in the test on closed-form arcs (``closed_forms.arc``) under a hold
rule written here; faults are applied to the messages (a twist scaled against its poses, a
pose jump, a gap, a wheel radius other than the robot's); ``regress`` runs in-process. The
fault x mode table is doc/bags.md's.
"""

import random
from xml.etree import ElementTree

from closed_forms import arc
import numpy as np
import pytest
from robodyn_ros.bag.synthetic import write_bag
from robodyn_ros.cli import regress

T0 = 1_700_000_000_000_000_000  # [ns]
PERIOD = 20_000_000  # [ns] 50 Hz, the default publish_rate
RADIUS, SEPARATION = 0.033, 0.160  # [m] diff_drive's default wheels
SEEDS = range(4)


def wheel_plan(seed, seconds=20.0):
    """
    Return piecewise-constant wheel speeds: (start [ns], right, left [rad/s]) every 1-2 s.

    Body twists of v 0.2..0.6 m/s, omega -0.5..0.5 rad/s (the inverse of ``body``).
    """
    rng = random.Random(seed)
    plan, t = [], 0
    while t < seconds * 1e9:
        v, w = rng.uniform(0.2, 0.6), rng.uniform(-0.5, 0.5)
        plan.append((t, (v + w * SEPARATION / 2) / RADIUS, (v - w * SEPARATION / 2) / RADIUS))
        t += rng.randint(10, 20) * 100_000_000  # on the commands' 0.1 s grid
    return plan


def body(right, left, radius=RADIUS):
    """Return (v, omega) of wheel speeds: the closed form v = r (wr + wl) / 2."""
    return radius * (right + left) / 2.0, radius * (right - left) / SEPARATION


def odometry(seed, rule='end', seconds=20.0, radius=RADIUS, jitter=0.0, period=PERIOD):
    """
    Return odometry rows (stamp, x, y, yaw, v, w) of a wheel plan, and the plan's commands.

    The pose over the interval into stamp k is the arc of the twist that ``rule`` says holds
    (the twist published at k is the one the robot drove into it: each command acts from the
    first stamp after its arrival).
    """
    rng = random.Random(seed + 1000)
    plan = wheel_plan(seed, seconds)
    stamps = [T0]
    while stamps[-1] < T0 + seconds * 1e9:
        stamps.append(stamps[-1] + int(period * (1.0 + jitter * rng.uniform(-1.0, 1.0))))
    twist = []
    for s in stamps:
        right, left = [(r, le) for start, r, le in plan if start < s - T0 or start == 0][-1]
        twist.append(body(right, left, radius))
    rows, pose = [], (0.0, 0.0, 0.0)
    for k, s in enumerate(stamps):
        if k:
            a, b = twist[k - 1], twist[k]
            v, w = {'start': a, 'end': b, 'mean': ((a[0] + b[0]) / 2, (a[1] + b[1]) / 2)}[rule]
            pose = arc(pose, v, w, (s - stamps[k - 1]) * 1e-9)
        rows.append((s, *pose, *twist[k]))
    commands = []  # every 0.1 s, half a period before a tick (a controller's rate)
    for k in range(int(seconds * 10) + 1):
        right, left = [(r, le) for start, r, le in plan if start <= k * 100_000_000][-1]
        commands.append((T0 + k * 100_000_000 - PERIOD // 2, [left, right]))
    return rows, commands


def scaled(rows, factor):
    """Return the rows with every twist times ``factor``, the poses unchanged."""
    return [(s, x, y, yaw, v * factor, w * factor) for s, x, y, yaw, v, w in rows]


def jumped(rows, k, dx=0.2):
    """Return the rows with the poses from message k on shifted by ``dx`` along x (a teleport)."""
    return [(s, x + dx if i >= k else x, y, yaw, v, w)
            for i, (s, x, y, yaw, v, w) in enumerate(rows)]


def gapped(rows, k, seconds):
    """Return the rows with ``seconds`` of messages dropped after message k (a gap)."""
    end = rows[k][0] + int(seconds * 1e9)
    return rows[:k + 1] + [row for row in rows[k + 1:] if row[0] >= end]


def run(capsys, *args):
    """Run regress in-process; return (exit code, stdout)."""
    try:
        code = regress.main([str(a) for a in args])
    except SystemExit as exc:
        code = exc.code
    return code, capsys.readouterr().out


@pytest.mark.parametrize('rule', ['start', 'end', 'mean'])
def test_the_hold_rule_is_detected_and_a_clean_odometry_passes(tmp_path, capsys, rule):
    for seed in SEEDS:
        rows, _ = odometry(seed, rule, jitter=0.2)
        write_bag(tmp_path / f'{rule}{seed}', odom=rows)
        code, out = run(capsys, tmp_path / f'{rule}{seed}', '--odometry-only')
        assert code == 0 and f'hold rule: {rule} (detected' in out, out
        assert 'jumps: 0' in out and 'result: PASS' in out
        pinned = 'start' if rule == 'end' else 'end'
        code, out = run(capsys, tmp_path / f'{rule}{seed}', '--odometry-only', '--hold-rule',
                        pinned)
        assert f'hold rule: {pinned} (given)' in out


@pytest.mark.parametrize('factor', [1.02, 1.05])
def test_a_twist_scaled_against_its_poses_fails_odometry_only(tmp_path, capsys, factor):
    for seed in SEEDS:
        rows, _ = odometry(seed, jitter=0.2)
        write_bag(tmp_path / f'clean{seed}', odom=rows)
        write_bag(tmp_path / f'scaled{seed}', odom=scaled(rows, factor))
        code, out = run(capsys, tmp_path / f'clean{seed}', '--odometry-only')
        assert code == 0, out
        code, out = run(capsys, tmp_path / f'scaled{seed}', '--odometry-only')
        assert code == 1 and 'result: FAIL (position error' in out, out
        code, out = run(capsys, tmp_path / f'scaled{seed}', '--odometry-only',
                        '--hold-rule', 'end')  # pinned: the rule never absorbs the fault
        assert code == 1, out


def test_a_pose_jump_fails_as_a_jump(tmp_path, capsys):
    for seed in SEEDS:
        rows, _ = odometry(seed)
        k = random.Random(seed).randrange(100, len(rows) - 100)
        write_bag(tmp_path / f'jump{seed}', odom=jumped(rows, k))
        code, out = run(capsys, tmp_path / f'jump{seed}', '--odometry-only')
        assert code == 1 and 'jumps: 1: 2.000e-01 m' in out, out
        assert f'at t={(rows[k - 1][0] - T0) * 1e-9:.3f} s' in out


def test_a_real_gap_passes_and_one_over_max_gap_fails(tmp_path, capsys):
    for seed in SEEDS:
        rows, _ = odometry(seed)
        k = random.Random(seed).randrange(100, len(rows) - 200)
        write_bag(tmp_path / f'gap{seed}', odom=gapped(rows, k, 1.5))
        code, out = run(capsys, tmp_path / f'gap{seed}', '--odometry-only')
        assert code == 0 and 'gaps: 1: 1.500 s at t=' in out, out
        assert 'max gap 2.000 s (100 x median spacing)' in out
        code, out = run(capsys, tmp_path / f'gap{seed}', '--odometry-only', '--max-gap', 1.0)
        assert code == 1 and 'result: FAIL (1 gap(s) over 1.000 s)' in out, out
        write_bag(tmp_path / f'long{seed}', odom=gapped(rows, k, 2.5))
        code, out = run(capsys, tmp_path / f'long{seed}', '--odometry-only')
        assert code == 1 and 'gap(s) over 2.000 s' in out, out


def test_a_nav2_like_odometry_passes_and_its_faults_fail(tmp_path, capsys):
    """Odometry every 36 ms +-20 % with a genuine 1.76 s gap; speed x1.05, a 0.5 m jump."""
    for seed in SEEDS[:2]:
        rows, _ = odometry(seed, 'end', seconds=30.0, jitter=0.2, period=36_000_000)
        rows = gapped(rows, len(rows) // 2, 1.76)
        faults = {'clean': (rows, 0), 'speed': (scaled(rows, 1.05), 1),
                  'jump': (jumped(rows, len(rows) // 4, 0.5), 1)}
        for name, (bag, expected) in faults.items():
            write_bag(tmp_path / f'{name}{seed}', odom=bag)
            code, out = run(capsys, tmp_path / f'{name}{seed}', '--odometry-only')
            assert code == expected, f'{name}:\n{out}'
        assert 'gaps: 1: 1.7' in out or 'gaps: 1: 1.8' in out
        assert 'max gap 3.5' in out or 'max gap 3.6' in out


FAULTS = {
    'clean': lambda rows: rows,
    'twist x1.05': lambda rows: scaled(rows, 1.05),
    'jump 0.2 m': lambda rows: jumped(rows, len(rows) // 2),
    'gap 2.5 s': lambda rows: gapped(rows, len(rows) // 2, 2.5),
    'wheel radius +2 %': None,  # the odometry of wheels 2 % larger than the robot's
}
MODES = {'odometry only': ['--odometry-only'], 'wheel speeds': ['--command', 'wheel_speeds']}
SEES = {  # the fault x mode table of doc/bags.md: True = the mode fails it
    'clean': (False, False),
    'twist x1.05': (True, False),
    'jump 0.2 m': (True, True),
    'gap 2.5 s': (True, True),
    'wheel radius +2 %': (False, True),
}


@pytest.mark.parametrize('fault', list(FAULTS))
def test_each_fault_fails_in_the_mode_that_sees_it(tmp_path, capsys, fault):
    for seed in SEEDS[:3]:
        rows, commands = odometry(seed, radius=RADIUS * 1.02 if FAULTS[fault] is None
                                  else RADIUS)
        write_bag(tmp_path / f'b{seed}', odom=(FAULTS[fault] or (lambda r: r))(rows),
                  wheel_speeds=commands)
        for (mode, options), fails in zip(MODES.items(), SEES[fault]):
            code, out = run(capsys, tmp_path / f'b{seed}', '-p', 'model:=diff_drive', *options)
            assert code == (1 if fails else 0), f'{fault} / {mode}:\n{out}'


def test_many_bags_one_table_junit_and_shards(tmp_path, capsys):
    corpus = tmp_path / 'corpus'
    for seed in range(4):
        rows, _ = odometry(seed, seconds=10.0)
        write_bag(corpus / 'clean' / f'c{seed}', odom=rows)
    rows, _ = odometry(9, seconds=10.0)
    write_bag(corpus / 'faulty' / 'nested' / 'f9', odom=scaled(rows, 1.05))
    (corpus / 'broken.mcap').write_bytes(b'not a bag')
    report = tmp_path / 'report.xml'
    try:
        code = regress.main([str(corpus), '--odometry-only', '--junit-xml', str(report)])
    finally:
        out, err = capsys.readouterr()
    assert code == 2 and f'regress: error: {corpus / "broken.mcap"}: ' in err  # named
    assert '6 bag(s), 6 verdict(s): 4 passed, 1 failed, 1 could not be read' in out
    assert f'{corpus / "faulty" / "nested" / "f9"}' in out and out.count('PASS') >= 4
    suite = ElementTree.parse(report).getroot().find('testsuite')
    assert (suite.get('tests'), suite.get('failures'), suite.get('errors')) == ('6', '1', '1')
    cases = {case.get('name'): case for case in suite.iter('testcase')}
    assert cases[str(corpus / 'faulty' / 'nested' / 'f9')].find('failure') is not None
    assert cases[str(corpus / 'broken.mcap')].find('error') is not None
    (corpus / 'broken.mcap').unlink()
    code, out = run(capsys, corpus / 'clean', corpus / 'faulty', '--odometry-only')
    assert code == 1 and 'result: FAIL' in out.splitlines()[-1]
    code, out = run(capsys, corpus / 'clean', '--odometry-only')
    assert code == 0 and out.splitlines()[-1] == 'result: PASS'
    shards = []
    for k in (1, 2, 3):
        code, out = run(capsys, corpus, '--odometry-only', '--shard', f'{k}/3',
                        '--junit-xml', tmp_path / f's{k}.xml')
        shards.append({case.get('name') for case in
                       ElementTree.parse(tmp_path / f's{k}.xml').getroot().iter('testcase')})
    every = {str(p) for p in [*(corpus / 'clean').iterdir(), corpus / 'faulty' / 'nested' / 'f9']}
    assert set().union(*shards) == every and sum(map(len, shards)) == len(every)
    again = run(capsys, corpus, '--odometry-only', '--shard', '2/3')[1]
    assert all(name in again for name in shards[1])  # the same shard on another run
    code, _ = run(capsys, tmp_path / 'nothing-here', '--odometry-only')
    assert code == 2
    (tmp_path / 'empty').mkdir()
    with pytest.raises(SystemExit) as exc:
        regress.main([str(tmp_path / 'empty')])
    assert exc.value.code == 2 and 'no bag found' in capsys.readouterr().err


def test_odometry_only_names_another_clock(tmp_path, capsys):
    rows, _ = odometry(0, seconds=4.0)
    wall = 1_780_000_000_000_000_000 - T0 + 928_000_000_000  # received 1.78e9 s later
    from robodyn_ros.bag.synthetic import odometry_message, write_messages
    from robodyn_ros.bag.typestore import serialize
    events = [(s + wall, '/odom', serialize(odometry_message(s, *rest), 'nav_msgs/msg/Odometry'))
              for s, *rest in rows]
    write_messages(tmp_path / 'sim', events, {'/odom': 'nav_msgs/msg/Odometry'})
    code, out = run(capsys, tmp_path / 'sim', '--odometry-only')
    assert code == 0, out
    assert f'received {wall * 1e-9:.6g} s after its stamps' in out
    assert 'stamped in another clock than the recorder' in out


def test_consistency_spread_ignores_a_scale_and_a_jump():
    from robodyn_ros.bag.consistency import judge
    rows, _ = odometry(3, jitter=0.2)
    steps = np.hypot(*np.diff(np.array(rows)[:, 1:3], axis=0).T)
    for bad, most in ((scaled(rows, 1.05), 0.05 * np.median(steps)), (jumped(rows, 500), 1e-6)):
        a = np.array(bad)
        check = judge(a[:, 0].astype(np.int64), a[:, 1:4], a[:, 4:], rule='end',
                      rule_source='given')
        assert check.spread_position < most  # below the scale's own residual, 5 % of a step
        assert len(check.jumps) == (bad is not rows and most == 1e-6)


@pytest.mark.parametrize('batch_bags', [64, 3])  # one batch, and batches of at most 3 bags
def test_bags_of_their_own_lengths_and_rates_keep_their_own_rows_in_one_batch(
        tmp_path, capsys, monkeypatch, batch_bags):
    monkeypatch.setattr(regress, 'BATCH_BAGS', batch_bags)
    bags = {  # name: (rows, result); lengths, jitter and rates differ row to row
        'a': (odometry(0, 'end', seconds=10.0, jitter=0.2)[0], 'PASS'),
        'b': (scaled(odometry(1, 'end', seconds=4.0)[0], 1.05), 'FAIL'),
        'c': (odometry(2, 'start', seconds=7.0, period=PERIOD // 2)[0], 'PASS'),
        'd': (gapped(odometry(3, 'mean', seconds=12.0)[0], 200, 2.5), 'FAIL'),
    }
    for name, (rows, _) in bags.items():
        write_bag(tmp_path / 'corpus' / name / 'bag', odom=rows)

    def rows_of(out):
        return {line.split()[0]: line.split()[1:] for line in out.splitlines()
                if line.startswith(str(tmp_path))}
    code, out = run(capsys, tmp_path / 'corpus', '--odometry-only')
    batch = rows_of(out)
    assert code == 1 and '4 bag(s), 4 verdict(s): 2 passed, 2 failed' in out, out
    for name, (_, result) in bags.items():
        code, alone = run(capsys, tmp_path / 'corpus' / name, '--odometry-only')
        row = batch[str(tmp_path / 'corpus' / name / 'bag')]
        assert row == rows_of(alone)[str(tmp_path / 'corpus' / name / 'bag')], name
        assert row[-1] == result and code == (0 if result == 'PASS' else 1), (name, out)
