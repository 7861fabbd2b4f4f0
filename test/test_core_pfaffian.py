"""
Pfaffian constraints along sampled trajectories, the bicycle's front wheel, slip detection.

Truths written here: an exact (zero-order-hold) trajectory is a chain of constant twists, so
its residual at the mid-step heading is zero to rounding; measured at the start heading it
would be v sin(omega dt / 2) (written out below); a pose pushed sideways by d over one
interval reads d / dt of lateral speed; the front wheel of a bicycle whose yaw rate is not
v tan(phi) / L reads (v tan(phi) / L - omega) L cos(phi).
"""

import math

import numpy as np
import pytest
from robodyn_ros.core import (
    constant_twist, constraint_names, CoreError, detect_slip, get_model, rollout,
    trajectory_residuals)

L_BASE = 0.33
WHEELED = ('unicycle', 'diff_drive', 'bicycle', 'unicycle_dynamic')


def random_controls(name, rng, n_steps, batch=()):
    """Return inputs in each model's useful range."""
    shape = batch + (n_steps,)
    if name == 'bicycle':
        return np.stack([rng.uniform(-1, 1, shape), rng.uniform(-0.6, 0.6, shape)], axis=-1)
    if name == 'diff_drive':
        return rng.uniform(-15, 15, shape + (2,))
    return rng.uniform(-1, 1, shape + (2,))


@pytest.mark.parametrize('name', ['unicycle', 'diff_drive', 'bicycle'])
@pytest.mark.parametrize('dt', [0.01, 0.5])
def test_exact_trajectories_have_zero_residual_at_any_step(name, dt):
    rng = np.random.default_rng(31)
    model = get_model(name)
    controls = random_controls(name, rng, 100, (8,))
    x0 = np.column_stack([rng.normal(size=(8, 2)), rng.uniform(-3, 3, 8)])
    states = rollout(model, x0, controls, dt, method='exact')
    residuals = trajectory_residuals(model, states, dt, controls)
    assert residuals.shape == (8, 100, len(constraint_names(model)))
    assert np.max(np.abs(residuals)) < 1e-12
    # Without controls the input-dependent constraints are left out.
    rear = trajectory_residuals(model, states, dt)
    assert rear.shape == (8, 100, 1)


def test_start_of_step_heading_would_show_a_spurious_residual():
    v, w, dt = 0.5, 1.0, 0.01
    states = rollout('unicycle', np.zeros(3), np.tile([v, w], (50, 1)), dt, method='exact')
    chord = np.diff(states[:, :2], axis=0) / dt
    start = chord[:, 0] * np.sin(states[:-1, 2]) - chord[:, 1] * np.cos(states[:-1, 2])
    # The chord of an arc leaves the start heading by omega dt / 2, at chord speed.
    spurious = -(2 * v / (w * dt)) * math.sin(w * dt / 2) * math.sin(w * dt / 2)
    np.testing.assert_allclose(start, spurious, rtol=1e-9)
    assert abs(spurious) > 2e-3
    mid = trajectory_residuals('unicycle', states, dt)[:, 0]
    assert np.max(np.abs(mid)) < 1e-14


def test_rk4_and_euler_residuals_and_the_extended_unicycle():
    rng = np.random.default_rng(32)
    controls = random_controls('unicycle', rng, 200)
    for method, bound in (('rk4', 1e-6), ('euler', 0.5)):
        states = rollout('unicycle', np.zeros(3), controls, 0.05, method=method)
        assert np.max(np.abs(trajectory_residuals('unicycle', states, 0.05))) < bound
    # Euler steps along the start heading: its residual is the spurious one above, exactly.
    euler = rollout('unicycle', np.zeros(3), np.tile([0.5, 1.0], (10, 1)), 0.1, method='euler')
    np.testing.assert_allclose(trajectory_residuals('unicycle', euler, 0.1)[:, 0],
                               0.5 * math.sin(0.05) / (math.sin(0.05) / 0.05), rtol=1e-12)
    # unicycle_dynamic, exact, under acceleration a: about a omega dt^2 / 12, second order.
    for dt in (0.1, 0.05):
        states = rollout('unicycle_dynamic', [0, 0, 0, 0.2], np.tile([1.0, 0.6], (10, 1)), dt,
                         method='exact')
        residual = trajectory_residuals('unicycle_dynamic', states, dt)[:, 0]
        np.testing.assert_allclose(residual, -0.6 * 1.0 * dt * dt / 12, rtol=2e-3)


def test_bicycle_front_wheel_constraint():
    model = get_model('bicycle')
    p = dict(model.param_defaults)
    rng = np.random.default_rng(33)
    x = rng.normal(size=(100, 3))
    u = np.column_stack([rng.uniform(-2, 2, 100), rng.uniform(-1.2, 1.2, 100)])
    x_dot = model.f(x, u, p)
    front = model.constraints[1]
    assert front.name == 'front_wheel' and front.needs_input
    np.testing.assert_allclose(front.residual(x, u, x_dot, p), 0.0, atol=1e-14)
    # A yaw rate off by d_omega: the front wheel slides by L d_omega cos(phi).
    d_omega = 0.3
    wrong = x_dot.copy()
    wrong[:, 2] += d_omega
    np.testing.assert_allclose(front.residual(x, u, wrong, p),
                               -L_BASE * d_omega * np.cos(u[:, 1]), atol=1e-14)
    # The rear wheel does not see it (it only constrains the direction of motion).
    np.testing.assert_allclose(model.constraint(x, wrong, p), 0.0, atol=1e-14)
    # A recorded trajectory turned too fast shows it in the front column only.
    controls = np.tile([1.0, 0.3], (20, 1))
    uni = rollout('unicycle', np.zeros(3), np.column_stack(
        [controls[:, 0], controls[:, 0] * math.tan(0.3) / L_BASE + d_omega]), 0.1)
    residuals = trajectory_residuals('bicycle', uni, 0.1, controls)
    np.testing.assert_allclose(residuals[:, 0], 0.0, atol=1e-13)
    np.testing.assert_allclose(residuals[:, 1], -L_BASE * d_omega * math.cos(0.3), rtol=1e-9)


def test_detect_slip_flags_a_sideways_push_at_uneven_stamps():
    rng = np.random.default_rng(34)
    dts = rng.uniform(0.015, 0.025, 300)  # jittered odometry stamps
    t = np.concatenate([[0.0], np.cumsum(dts)])
    poses = [np.array([0.0, 0.0, 0.3])]
    for k, dt in enumerate(dts):
        u = (0.6, 0.8 if k < 150 else -0.5)
        poses.append(np.asarray(rollout('unicycle', poses[-1], [u], dt)[-1]))
    poses = np.array(poses)
    clean = detect_slip(t, poses, threshold=1e-6)
    assert not clean.slipping.any() and clean.intervals == []
    assert clean.max_lateral_speed < 1e-12
    # Push 2 cm to the robot's left over intervals 100..104.
    pushed = poses.copy()
    for k in range(100, 105):
        left = np.array([-math.sin(poses[k, 2]), math.cos(poses[k, 2])])
        pushed[k + 1:, :2] += 0.004 * left
    report = detect_slip(t, pushed, threshold=0.05)
    assert np.flatnonzero(report.slipping).tolist() == list(range(100, 105))
    assert len(report.intervals) == 1
    start, end, peak = report.intervals[0]
    assert (start, end) == (t[100], t[105])
    np.testing.assert_allclose(report.lateral_speed[100:105], 0.004 / dts[100:105], rtol=0.02)
    assert peak == pytest.approx(np.max(0.004 / dts[100:105]), rel=0.02)


def test_constant_twist_inverts_a_sideways_twist():
    # A holonomic motion with body velocity (0.4, -0.2) and omega = 0.9 over 0.3 s.
    v_x, v_y, w, dt = 0.4, -0.2, 0.9, 0.3
    theta0 = 0.7
    h = w * dt / 2
    c, s = math.cos(theta0 + h), math.sin(theta0 + h)
    chord = dt * math.sin(h) / h * np.array([v_x * c - v_y * s, v_x * s + v_y * c])
    poses = np.array([[1.0, 2.0, theta0], [1.0 + chord[0], 2.0 + chord[1], theta0 + w * dt]])
    got = constant_twist(poses, dt)
    np.testing.assert_allclose([g[0] for g in got], [v_x, v_y, w, theta0 + h], rtol=1e-13)


@pytest.mark.parametrize('call, pattern', [
    (lambda: trajectory_residuals('double_integrator', np.zeros((3, 4)), 0.1),
     'no Pfaffian constraint'),
    (lambda: trajectory_residuals('unicycle', np.zeros((1, 3)), 0.1), 'with T >= 1'),
    (lambda: trajectory_residuals('unicycle', np.zeros((3, 4)), 0.1), r'shape \(T \+ 1, 3\)'),
    (lambda: trajectory_residuals('bicycle', np.zeros((3, 3)), 0.1, np.zeros((3, 2))),
     r'controls must have shape \(2, 2\)'),
    (lambda: trajectory_residuals('unicycle', np.full((3, 3), math.nan), 0.1), 'not finite'),
    (lambda: detect_slip([0.0, 0.1, 0.1], np.zeros((3, 3))), 'increase strictly'),
    (lambda: detect_slip([0.0, 0.1], np.zeros((3, 3))), r'shape \(N, 3\)'),
    (lambda: detect_slip([0.0, 0.1], np.zeros((2, 3)), threshold=0.0), 'threshold'),
])
def test_bad_arguments_are_refused(call, pattern):
    with pytest.raises(CoreError, match=pattern):
        call()


def test_every_wheeled_model_lists_its_constraints():
    for name in WHEELED:
        names = constraint_names(name)
        assert names == (('rear_wheel', 'front_wheel') if name == 'bicycle' else ('no_slip',))
    assert constraint_names('double_integrator') == ()
