"""
A synthetic fleet bag of a head-on stop, written in closed form, replays exactly only together.

No DDS: the test writes the bag (``bag.synthetic``) of two unicycles ``a`` and ``b`` with
footprint radius R, 2 m apart on the x axis, facing each other, each applying (V, 0) at every
tick. The stop in closed form (``core.world.gate_steps``' rule, doc/bags.md): both step V dt
while the centres stay at least 2 R apart after the pair's two steps; the first tick whose two
steps would leave them closer is refused for both, and so is every later one (they keep
pushing). With 2 m, R = 0.25 m and V dt = 8 mm: M = 93 steps taken (a gap of 0.512 m), then
N - M steps refused. Replayed each alone, each robot drives on: (N - M) V dt too far.
"""

import subprocess
import sys

import pytest
from robodyn_ros.bag.synthetic import robot_messages, write_messages

R = 0.25  # [m]
V = 0.4  # [m/s]
DT_NS = 20_000_000  # 50 Hz
N = 150  # ticks after the start
T0 = 1_700_000_000_000_000_000
M = 93  # steps taken: 2 - 2 * 0.008 * m >= 2 R for m <= 93 (93.75)


def _x(x0, direction, k):
    """Return a robot's x after tick k (closed form: M steps of V dt, then held)."""
    return x0 + direction * V * DT_NS * 1e-9 * min(k, M)


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    """Write the fleet recording (legacy applied-input layout) and its parameter file."""
    tmp = tmp_path_factory.mktemp('stop')
    events, types = [], {}
    for name, x0, direction, yaw in (('a', -1.0, 1.0, 0.0), ('b', 1.0, -1.0, 3.141592653589793)):
        odom, applied = [], []
        for k in range(N + 1):
            moved = 0 < k <= M
            odom.append((T0 + k * DT_NS, _x(x0, direction, k), 0.0, yaw,
                         V if moved else 0.0, 0.0))
            if k:
                applied.append((T0 + k * DT_NS, V if moved else 0.0, 0.0, V, 0.0))
        more, kinds = robot_messages(robot=name, odom=odom, cmd_vel_applied=applied)
        events += more
        types.update(kinds)
    write_messages(tmp / 'stop', events, types)
    params = tmp / 'fleet.yaml'
    params.write_text('robodyn_sim:\n  ros__parameters:\n    robots: [a, b]\n'
                      f'    model: unicycle\n    footprint_radius: {R}\n'
                      '    a: {initial_pose: {x: -1.0}}\n'
                      '    b: {initial_pose: {x: 1.0, yaw: 3.141592653589793}}\n')
    return tmp / 'stop', params


def _regress(bag, *args):
    path, params = bag
    return subprocess.run([sys.executable, '-m', 'robodyn_ros.cli.regress', str(path),
                           '--params-file', str(params), *args],
                          capture_output=True, text=True, timeout=120)


def test_the_closed_form_stop_is_two_radii_apart():
    gap = _x(1.0, -1.0, N) - _x(-1.0, 1.0, N)
    assert 2 * R <= gap < 2 * R + 2 * V * DT_NS * 1e-9
    assert _x(1.0, -1.0, M - 1) - _x(-1.0, 1.0, M - 1) - 2 * V * DT_NS * 1e-9 >= 2 * R


def test_replayed_together_the_stop_and_its_refusals_are_exact(bag):
    run = _regress(bag)
    assert run.returncode == 0, run.stdout + run.stderr
    assert 'robots a, b replayed together' in run.stderr
    for name in 'ab':
        assert f'== robot {name}: PASS' in run.stdout
    assert run.stdout.count(f'collisions: {N - M} step(s) not taken') == 2
    one = _regress(bag, '--robot', 'a')
    assert one.returncode == 0, one.stdout + one.stderr
    assert 'b only as obstacles' in one.stderr
    assert f'collisions: {N - M} step(s)' in one.stdout
    # From the configured initial poses, the first recorded odometry being the first tick.
    config = _regress(bag, '--start', 'config')
    assert config.returncode == 0, config.stdout + config.stderr
    assert config.stdout.count(f'collisions: {N - M} step(s) not taken') == 2
    assert config.stdout.count('start from config') == 2


def test_replayed_alone_each_robot_drives_through_the_other(bag):
    run = _regress(bag, '--alone')
    assert run.returncode == 1, run.stdout + run.stderr
    assert 'replayed together' not in run.stderr
    assert run.stdout.count('collisions: 0 step(s)') == 2
    error = f'{(N - M) * V * DT_NS * 1e-9:.3e}'  # the refused steps, driven
    for name in 'ab':
        assert f'== robot {name}: FAIL' in run.stdout
        assert f'  {name}      unicycle  {N}    {error}' in run.stdout, run.stdout


def test_plot_draws_both_and_fails_as_regress_does(bag, tmp_path):
    path, params = bag

    def plot(*args):
        return subprocess.run([sys.executable, '-m', 'robodyn_ros.cli.plot', str(path),
                               '--params-file', str(params), '-o', str(tmp_path / 'p.png'),
                               *args], capture_output=True, text=True, timeout=120)

    together = plot()
    assert together.returncode == 0, together.stdout + together.stderr
    assert 'wrote' in together.stdout and ': a, b' in together.stdout
    alone = plot('--alone')
    assert alone.returncode == 1, alone.stdout + alone.stderr
    assert (tmp_path / 'p.png').read_bytes()[:4] == b'\x89PNG'
    for name in 'ab':
        assert f'plot: robot {name}: max {(N - M) * V * DT_NS * 1e-9:.3e} m' in alone.stderr
