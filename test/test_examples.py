"""
Every chapter example runs headless (matplotlib Agg) and its numbers match the truth.

Each script is run as a user runs it (``python examples/<name>.py --out DIR --quick``); its
figure must be a PNG file and its printed numbers (also written to DIR/<name>.json) are
checked against closed forms written here: the IVP's exact solution and its orders, the arc
chain (closed_forms.arc), the inverse kinematics of each model, the Problems' bounds, random
walk statistics and the double integrator's zero-order-hold polynomial. Timings are printed
by the examples, never asserted.
"""

import importlib.util
import json
import math
import os
import pathlib
import subprocess
import sys

from closed_forms import arc
import numpy as np
import pytest

EXAMPLES = pathlib.Path(__file__).resolve().parent.parent / 'examples'
# odometry_slip (a bag tool, not a chapter part) has its own test below.
SCRIPTS = ('ch1_constraints', 'ch1_ivp_convergence', 'ch1_robot_models',
           'ch1_problem1_odeint', 'ch1_problem2_robot_dynamics',
           'ch1_problem3_double_integrator', 'ch1_pendulum', 'ch1_linear_models',
           'ch1_kinematic_models')
NOTEBOOKS = SCRIPTS + ('dubins_car',)


def example_module(name):
    """Import an example as a module (for the data its program is made of)."""
    sys.path.insert(0, str(EXAMPLES))
    try:
        spec = importlib.util.spec_from_file_location(name, EXAMPLES / f'{name}.py')
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(EXAMPLES))
    return module


def run_example(name, out, *args):
    """Run an example headless; return its stdout and numbers."""
    env = dict(os.environ, MPLBACKEND='Agg')
    proc = subprocess.run([sys.executable, str(EXAMPLES / f'{name}.py'), '--out', str(out),
                           '--quick', *args], capture_output=True, text=True, env=env,
                          cwd=str(out), timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    png = out / f'{name}.png'
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert png.stat().st_size > 10_000
    return proc.stdout, json.loads((out / f'{name}.json').read_text())


def test_every_example_is_tested():
    assert sorted(p.stem for p in EXAMPLES.glob('ch1_*.py')) == sorted(SCRIPTS)
    assert sorted(p.stem for p in EXAMPLES.glob('*.ipynb')) == sorted(NOTEBOOKS)


def test_ivp_convergence(tmp_path):
    out, numbers = run_example('ch1_ivp_convergence', tmp_path)
    x10 = math.exp((10.0 - math.sin(10.0) * math.cos(10.0)) / 2)
    assert numbers['x_true_tf'] == pytest.approx(x10, rel=1e-15)
    for method, order in (('euler', 1.0), ('midpoint', 2.0), ('rk4', 4.0)):
        assert numbers['slopes'][method] == pytest.approx(order, abs=0.05)
        errors = numbers['errors'][method]
        assert all(b < a for a, b in zip(errors, errors[1:]))
        assert math.log2(errors[-2] / errors[-1]) == pytest.approx(order, abs=0.05)
        # The figure's final value is the error at dt = 0.5 (the first row).
        assert abs(numbers['figure_final'][method] - x10) == pytest.approx(errors[0], rel=1e-12)
    assert numbers['figure_final']['rk4'] == pytest.approx(x10, rel=3e-3)
    assert numbers['figure_final']['euler'] < 0.5 * x10  # Figure 1.7: Euler far below
    if 'lsoda_error' in numbers:
        assert numbers['lsoda_error'] < 1e-6 * x10
    assert 'observed order' in out and 'fitted slopes' in out


def test_robot_models(tmp_path):
    _, numbers = run_example('ch1_robot_models', tmp_path)
    program = example_module('ch1_robot_models')
    pose = (0.0, 0.0, 0.0)
    for duration, w in program.SEGMENTS:
        pose = arc(pose, program.V, w, duration)
    assert numbers['truth_final'][:2] == pytest.approx(pose[:2], abs=1e-12)
    v, w_left = program.V, program.SEGMENTS[1][1]
    r, sep, base = 0.033, 0.160, 0.33
    expected_inputs = {'unicycle': [v, w_left],
                       'diff_drive': [(v + w_left * sep / 2) / r, (v - w_left * sep / 2) / r],
                       'bicycle': [v, math.atan(w_left * base / v)],
                       'unicycle_dynamic': [w_left, 0.0]}
    for name, result in numbers['models'].items():
        assert result['final'][:2] == pytest.approx(pose[:2], abs=1e-11)
        assert math.remainder(result['final'][2] - pose[2], 2 * math.pi) == \
            pytest.approx(0.0, abs=1e-11)
        assert result['max_deviation'] < 1e-11
        assert 0.01 < result['euler_max_deviation'] < 0.5  # Euler at dt = 0.25 s drifts
        assert result['left_turn_input'] == pytest.approx(expected_inputs[name], rel=1e-12,
                                                          abs=1e-15)
    assert sorted(numbers['models']) == sorted(expected_inputs)


def test_problem1_odeint(tmp_path):
    pytest.importorskip('scipy.integrate', reason='scipy is not installed (lsoda needs it)')
    _, numbers = run_example('ch1_problem1_odeint', tmp_path)
    assert numbers['lsoda']['energy_drift'] < 1e-7
    assert 1e-7 < numbers['rk4']['energy_drift'] < 1e-2
    assert numbers['lsoda']['small_angle_rel_error'] < 1e-5
    assert numbers['rk4']['small_angle_rel_error'] < 1e-3
    assert numbers['odeint']['energy_drift'] < 1e-7
    assert numbers['odeint']['small_angle_rel_error'] < 1e-5
    # One solve over the horizon: fewer evaluations than one restart per sample would need.
    assert numbers['rk4']['f_evaluations'] == 4 * 200
    assert numbers['odeint']['f_evaluations'] < 10 * 200
    bike = numbers['bicycle_error']  # against scipy's odeint at rtol 1e-13, here
    assert bike['rk4'] < 1e-7  # phi(t) = 0.3 sin t sampled inside each RK4 step of 0.01 s
    assert bike['odeint rtol=1e-10'] < 1e-8 and bike['lsoda rtol=1e-10'] < 1e-8
    assert 1e-8 < bike['lsoda rtol=1e-6'] < 1e-4
    assert bike['euler'] > 1e-3 and bike['rk4, phi held'] > 1e-3


def test_problem2_robot_dynamics(tmp_path):
    _, numbers = run_example('ch1_problem2_robot_dynamics', tmp_path)
    program = example_module('ch1_problem2_robot_dynamics')
    assert numbers['max_abs_applied'] == [0.75, 1.0]
    assert numbers['clean_equals_core_rollout']
    u = program.controls()
    theta = program.DT * np.clip(u[:, 1], -1.0, 1.0).sum()  # Euler integrates theta exactly
    sigma = program.NOISE_STD[2] * math.sqrt(len(u) * program.DT)
    n = numbers['n_batch']
    assert numbers['theta_mean_expected'] == pytest.approx(theta, abs=1e-12)
    assert numbers['theta_std_expected'] == pytest.approx(sigma, rel=1e-12)
    assert numbers['theta_mean'] == pytest.approx(theta, abs=4 * sigma / math.sqrt(n))
    assert numbers['theta_std'] == pytest.approx(sigma, rel=4 / math.sqrt(2 * n))
    assert numbers['spread_xy_final'] > 0.01  # the disturbances do spread the rollouts


def test_problem3_double_integrator(tmp_path):
    out, numbers = run_example('ch1_problem3_double_integrator', tmp_path)
    program = example_module('ch1_problem3_double_integrator')
    n_steps, dt = numbers['n_steps'], program.DT
    u = program.controls(n_steps)
    # p_T = p_0 + T dt v_0 + sum_k (v_k dt + a_k dt^2 / 2), v_k = v_0 + dt sum_{j<k} a_j.
    v = program.X0[2:] + dt * np.vstack([np.zeros(2), np.cumsum(u, axis=0)])
    p = program.X0[:2] + np.sum(v[:-1] * dt + u * dt * dt / 2, axis=0)
    assert numbers['truth_final'] == pytest.approx(np.concatenate([p, v[-1]]), abs=1e-12)
    for error in numbers['errors'].values():
        assert error < 1e-12
    assert numbers['batched_equals_looped']
    sigma = program.NOISE_STD[2] * math.sqrt(n_steps * dt)
    n = numbers['n_batch']
    for stds in numbers['v_std'].values():
        assert stds == pytest.approx([sigma, sigma], rel=4 / math.sqrt(2 * n))
    assert 'speed-up' in out


def test_constraints(tmp_path):
    _, numbers = run_example('ch1_constraints', tmp_path)
    program = example_module('ch1_constraints')
    for dt, peak in numbers['residuals'].items():
        h = program.W * float(dt) / 2
        sinc = math.sin(h) / h
        assert peak['exact, mid-step heading'] < 1e-13
        # An arc's chord (length v dt sinc(h)) leaves the start heading by h; Euler's step
        # (length v dt along the start heading) leaves the mid-step heading by h.
        assert peak['exact, start heading'] == pytest.approx(program.V * sinc * math.sin(h),
                                                             rel=1e-9)
        assert peak['euler, mid-step heading'] == pytest.approx(
            program.V * math.sin(h) / sinc, rel=1e-9)
    bike = numbers['bicycle']
    assert max(bike['exact_max']) < 1e-13 and bike['too_fast_rear_max'] < 1e-13
    assert bike['too_fast_front'] == pytest.approx(-0.33 * 0.2 * math.cos(0.3), rel=1e-9)
    slip = numbers['slip']
    assert slip['flagged'] == list(range(100, 105)) and len(slip['intervals']) == 1
    assert 0.004 / 0.025 < slip['max_lateral_speed'] < 0.004 / 0.015


def test_pendulum_constraint_drift(tmp_path):
    _, numbers = run_example('ch1_pendulum', tmp_path)
    drift = [numbers[m]['rod_drift'] for m in ('euler', 'midpoint', 'rk4', 'lsoda')]
    assert all(b < a / 10 for a, b in zip(drift, drift[1:]))
    assert drift[2] < 1e-5 and drift[3] < 1e-7
    # The (x, y) model (eq. 1.23) follows the theta model (eq. 1.24) as closely as it integrates.
    assert numbers['lsoda']['distance_to_theta_model'] < 1e-7
    assert numbers['rk4']['distance_to_theta_model'] < 1e-5
    assert numbers['theta_energy_drift'] < 1e-8


def test_linear_models(tmp_path):
    _, numbers = run_example('ch1_linear_models', tmp_path)
    assert numbers['msd']['exact'] < 1e-14  # the zero-order hold of a constant force is exact
    assert 1e-7 < numbers['msd']['rk4'] < 1e-3 and numbers['msd']['euler'] > 1e-2
    assert numbers['newton_error'] < 1e-12 and numbers['superposition_error'] < 1e-13
    assert numbers['time_varying_error'] < 1e-5 and numbers['output_is_square']


def test_kinematic_models(tmp_path):
    _, numbers = run_example('ch1_kinematic_models', tmp_path)
    program = example_module('ch1_kinematic_models')
    for name in ('unicycle', 'bicycle'):
        assert numbers[name]['max_abs_AG'] < 1e-15
        assert numbers[name]['max_core_residual'] < 1e-14
        assert numbers[name]['rank_G'] == 2
    assert numbers['bicycle_g_vs_core'] < 1e-12
    # Two arcs of radius R = v / w (left, right), then straight back over their x extent.
    v, w, t_arc, dt = program.PARK_V, program.PARK_W, program.PARK_T, 0.01
    radius = v / w
    back = round(2 * radius * math.sin(w * t_arc) / v / dt)
    x, y, theta = numbers['parking_final']
    assert y == pytest.approx(2 * radius * (1 - math.cos(w * t_arc)), abs=1e-9)
    assert x == pytest.approx(2 * radius * math.sin(w * t_arc) - v * back * dt, abs=1e-9)
    assert theta == pytest.approx(0.0, abs=1e-12)


def test_dubins_car_in_ten_lines(tmp_path):
    script = EXAMPLES / 'dubins_car.py'
    assert len(script.read_text().splitlines()) <= 10  # flake8-clean: test_flake8
    readme = (EXAMPLES.parent / 'README.md').read_text()
    assert script.read_text() in readme  # the README's "Your own model" shows all of it
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          cwd=str(tmp_path), timeout=120)
    assert proc.returncode == 0, proc.stderr
    final = np.array(proc.stdout.strip().strip('[]').split(), dtype=float)
    # omega = 0.5 rad/s at 1 m/s from the origin: the circle of radius 2 m, 10 s (RK4).
    np.testing.assert_allclose(final, [2 * math.sin(5.0), 2 * (1 - math.cos(5.0)), 5.0],
                               atol=1e-7)


def test_notebooks_are_their_scripts_without_outputs():
    jupytext = pytest.importorskip('jupytext', reason='jupytext is not installed')
    nbformat = pytest.importorskip('nbformat', reason='nbformat is not installed')
    for name in NOTEBOOKS:
        paired = jupytext.read(EXAMPLES / f'{name}.py')
        stored = nbformat.read(EXAMPLES / f'{name}.ipynb', as_version=4)
        assert [(c.cell_type, c.source) for c in stored.cells] == \
            [(c.cell_type, c.source) for c in paired.cells], \
            f'{name}.ipynb differs from {name}.py: jupytext --sync examples/{name}.py'
        for cell in stored.cells:
            assert not cell.get('outputs') and cell.get('execution_count') is None, name


def test_notebooks_run_in_one_kernel():
    # Every notebook, one after the other in one kernel (one start-up, imports shared).
    nbclient = pytest.importorskip('nbclient', reason='nbclient is not installed')
    nbformat = pytest.importorskip('nbformat', reason='nbformat is not installed')
    from jupyter_client import KernelManager
    manager = KernelManager(kernel_name='python3')
    manager.start_kernel(cwd=str(EXAMPLES), env=dict(
        os.environ, MPLBACKEND='Agg', ROBODYN_EXAMPLE_ARGS='--quick'))
    try:
        for name in NOTEBOOKS:
            notebook = nbformat.read(EXAMPLES / f'{name}.ipynb', as_version=4)
            nbclient.NotebookClient(notebook, km=manager, timeout=300).execute()
            text = ''.join(o.get('text', '') for c in notebook.cells
                           for o in c.get('outputs', []))
            assert text.strip(), f'{name}.ipynb printed nothing'
            if name == 'dubins_car':
                assert '1.43267563' in text  # 2 (1 - cos 5), as the script prints
            else:
                assert '----' in text, f'{name}.ipynb printed no table'
    finally:
        manager.shutdown_kernel(now=True)


DATA = pathlib.Path(__file__).resolve().parent / 'data'


def test_odometry_slip_on_recorded_bags(tmp_path):
    # A golden bag without process noise: the node's exact arcs read no lateral speed.
    _, clean = run_example('odometry_slip', tmp_path, str(DATA / 'unicycle_limits'),
                           '--threshold', '1e-9')
    assert clean['max_lateral_speed'] < 1e-12 and clean['slipping_intervals'] == 0
    # diff_drive_figure_eight was recorded with process noise of 0.002 m / sqrt(s) on x and y
    # (its metadata): the lateral displacement per tick has std 0.002 sqrt(dt), a lateral
    # speed of rms 0.002 / sqrt(dt).
    _, noisy = run_example('odometry_slip', tmp_path, str(DATA / 'diff_drive_figure_eight'),
                           '--threshold', '0.03')
    assert noisy['median_dt'] == pytest.approx(0.02, abs=1e-6)
    rms = 0.002 / math.sqrt(0.02)
    assert noisy['rms_lateral_speed'] == pytest.approx(rms, rel=4 / math.sqrt(2 * 875))
    assert noisy['slipping_intervals'] > 0 and noisy['max_lateral_speed'] > 0.03
    proc = subprocess.run([sys.executable, str(EXAMPLES / 'odometry_slip.py'),
                           str(tmp_path / 'missing'), '--out', str(tmp_path)],
                          capture_output=True, text=True, timeout=120,
                          env=dict(os.environ, MPLBACKEND='Agg'))
    assert proc.returncode == 1 and 'Traceback' not in proc.stderr
    assert proc.stderr.strip().count('\n') == 0 and 'missing' in proc.stderr
