"""
Wheeled models against closed forms written out here, not taken from the core.

- Constant-input arcs: x(t) = x0 + R (sin(theta0 + w t) - sin theta0),
  y(t) = y0 - R (cos(theta0 + w t) - cos theta0), R = v / w: the exact discretisation within
  1e-12 m over 100 s, RK4 at dt = 0.01 within 1e-9 m, for unicycle, diff drive and bicycle.
- The straight-line limit w -> 0 against a 50-digit decimal evaluation of the same arc.
- Diff drive == unicycle under v = r (w_r + w_l) / 2, w = r (w_r - w_l) / L; bicycle ==
  unicycle with w = v tan(phi) / L.
- No-slip (Pfaffian) residual x_dot sin(theta) - y_dot cos(theta) <= 1e-12 on every
  trajectory; each exact step's chord points along the mid-step heading.
- Heading reported in (-pi, pi] without breaking the motion across the wrap.
"""

import dataclasses
from decimal import Decimal, getcontext
import math

import numpy as np
import pytest
from robodyn_ros.core import (
    body_velocity, CoreError, CountingRhs, get_model, integrator_names,
    MODELS, resolve_params, rollout, step, wrap_angle)

X0 = (0.4, -1.3, 2.9)  # [m, m, rad], close to the wrap so every long run crosses it
R_WHEEL, L_TRACK = 0.033, 0.160  # diff_drive defaults [m]
L_BASE = 0.33  # bicycle default wheelbase [m]


def circle(x0, v, w, t):
    """Closed-form pose at time t [s] for constant (v [m/s], w [rad/s]), heading unwrapped."""
    x, y, th = x0
    if w == 0.0:
        return np.array([x + v * t * math.cos(th), y + v * t * math.sin(th), th])
    radius = v / w
    th1 = th + w * t
    return np.array([x + radius * (math.sin(th1) - math.sin(th)),
                     y - radius * (math.cos(th1) - math.cos(th)), th1])


def angle_error(a, b):
    """Smallest absolute difference of two angles."""
    return abs(math.remainder(a - b, 2.0 * math.pi))


def wheel_case(name):
    """(constant input, equivalent unicycle (v, w)) per wheeled model."""
    if name == 'unicycle':
        return (0.5, 0.2), (0.5, 0.2)
    if name == 'diff_drive':
        w_r, w_l = 16.0, 12.0  # [rad/s]
        return (w_r, w_l), (R_WHEEL * (w_r + w_l) / 2.0, R_WHEEL * (w_r - w_l) / L_TRACK)
    v, phi = 0.6, 0.25  # [m/s], [rad]
    return (v, phi), (v, v * math.tan(phi) / L_BASE)


WHEELED = ('unicycle', 'diff_drive', 'bicycle')


@pytest.mark.parametrize('name', WHEELED)
@pytest.mark.parametrize('method, dt, tolerance', [
    ('exact', 100.0, 1e-12), ('exact', 2.5, 1e-12), ('exact', 0.1, 1e-12),
    # 10^4 steps: the heading, a float64 near 3 rad, is rounded 10^4 times when w dt is added
    # (2.2e-16 rad each); that, not the discretisation, is what is left at R = 2.5 m.
    ('exact', 0.01, 1e-11),
    ('rk4', 0.01, 1e-9)])
def test_constant_input_arc_against_closed_form(name, method, dt, tolerance):
    u, (v, w) = wheel_case(name)
    n_steps = round(100.0 / dt)
    states = rollout(name, X0, np.tile(u, (n_steps, 1)), dt, method=method)
    times = np.arange(n_steps + 1) * dt
    truth = np.array([circle(X0, v, w, t) for t in times])
    assert np.max(np.hypot(states[:, 0] - truth[:, 0], states[:, 1] - truth[:, 1])) < tolerance
    assert max(angle_error(a, b) for a, b in zip(states[:, 2], truth[:, 2])) < tolerance


def test_lower_order_methods_are_less_accurate_on_the_arc():
    u, (v, w) = wheel_case('unicycle')
    truth = circle(X0, v, w, 100.0)
    errors = {}
    for method in ('euler', 'midpoint', 'rk4'):
        end = rollout('unicycle', X0, np.tile(u, (10000, 1)), 0.01, method=method)[-1]
        errors[method] = math.hypot(end[0] - truth[0], end[1] - truth[1])
    assert errors['rk4'] < errors['midpoint'] < errors['euler'] < 1e-2


def decimal_sin_cos(x, digits=50):
    """Sine and cosine of a Decimal by their Taylor series (independent of libm)."""
    getcontext().prec = digits + 10
    # Reduce to |x| <= pi/4-ish is unnecessary for the small arguments used here (|x| < 4).
    term_s, term_c = x, Decimal(1)
    s, c = term_s, term_c
    x2 = x * x
    n = 1
    eps = Decimal(10) ** -(digits + 5)
    while abs(term_s) > eps or abs(term_c) > eps:
        term_s = -term_s * x2 / ((2 * n) * (2 * n + 1))
        term_c = -term_c * x2 / ((2 * n - 1) * (2 * n))
        s += term_s
        c += term_c
        n += 1
    return s, c


def decimal_arc(theta, v, w, dt):
    """50-digit displacement (dx, dy) of the arc; the w = 0 case is the straight line."""
    th, v, w, dt = Decimal(theta), Decimal(v), Decimal(w), Decimal(dt)
    s0, c0 = decimal_sin_cos(th)
    if abs(w) < Decimal('1e-40'):
        # The arc differs from the straight line by ~v w dt^2 / 2, below any float here.
        return float(v * dt * c0), float(v * dt * s0)
    s1, c1 = decimal_sin_cos(th + w * dt)
    return float(v / w * (s1 - s0)), float(-v / w * (c1 - c0))


@pytest.mark.parametrize('w', [0.0, 1e-300, 1e-15, -3e-12, 1e-9, 1e-6, -4e-4, 9.99e-4,
                               1.0001e-3, -2e-3, 0.05, 1.3])
def test_exact_step_keeps_full_precision_as_omega_goes_to_zero(w):
    theta, v, dt = 0.7, 1.2, 0.8
    truth = decimal_arc(theta, v, w, dt)
    for x in (np.array([0.0, 0.0, theta]), np.array([[0.0, 0.0, theta]] * 2)):
        x_next = step('unicycle', x, [v, w], dt, method='exact').reshape(-1, 3)[0]
        # Relative to the displacement (~1 m): a few units in the last place.
        assert abs(x_next[0] - truth[0]) <= 4e-16
        assert abs(x_next[1] - truth[1]) <= 4e-16


@pytest.mark.parametrize('method', ['exact', 'euler', 'midpoint', 'rk4'])
def test_diff_drive_equals_unicycle_under_wheel_mapping(method):
    rng = np.random.default_rng(7)
    wheels = rng.uniform(-20.0, 20.0, size=(200, 2))  # (w_r, w_l) [rad/s]
    twist = np.stack([R_WHEEL * (wheels[:, 0] + wheels[:, 1]) / 2.0,
                      R_WHEEL * (wheels[:, 0] - wheels[:, 1]) / L_TRACK], axis=1)
    diff = rollout('diff_drive', X0, wheels, 0.05, method=method)
    uni = rollout('unicycle', X0, twist, 0.05, method=method)
    np.testing.assert_allclose(diff, uni, rtol=0, atol=1e-12)


@pytest.mark.parametrize('method', ['exact', 'euler', 'midpoint', 'rk4'])
def test_bicycle_equals_unicycle_with_yaw_rate_from_steering(method):
    rng = np.random.default_rng(8)
    controls = np.stack([rng.uniform(-1.0, 1.0, 200), rng.uniform(-0.6, 0.6, 200)], axis=1)
    twist = np.stack([controls[:, 0], controls[:, 0] * np.tan(controls[:, 1]) / L_BASE],
                     axis=1)
    bike = rollout('bicycle', X0, controls, 0.05, method=method)
    uni = rollout('unicycle', X0, twist, 0.05, method=method)
    np.testing.assert_allclose(bike, uni, rtol=0, atol=1e-12)


@pytest.mark.parametrize('name', ['unicycle', 'diff_drive', 'bicycle', 'unicycle_dynamic'])
def test_every_trajectory_satisfies_the_no_slip_constraint(name):
    model = get_model(name)
    p = dict(model.param_defaults)
    rng = np.random.default_rng(11)
    x0 = rng.normal(size=(50, model.n_states))
    controls = rng.uniform(-1.0, 1.0, size=(50, 200, model.n_inputs))
    for method in integrator_names(model):
        states = rollout(model, x0, controls, 0.05, method=method)
        x = states[:, :-1]
        x_dot = model.f(x, controls, p)
        residual = model.constraint(x, x_dot, p)
        assert residual.shape == x.shape[:-1]
        assert np.max(np.abs(residual)) <= 1e-12
        # The residual is the lateral velocity: a sideways velocity shows up in it.
        slipping = x_dot.copy()
        slipping[..., 0] -= 0.1 * np.sin(x[..., 2])
        slipping[..., 1] += 0.1 * np.cos(x[..., 2])
        np.testing.assert_allclose(model.constraint(x, slipping, p), -0.1, atol=1e-12)
    assert MODELS['double_integrator'].constraint is None


@pytest.mark.parametrize('name', WHEELED)
def test_exact_step_chord_points_along_mid_step_heading(name):
    model = get_model(name)
    p = dict(model.param_defaults)
    rng = np.random.default_rng(12)
    x = rng.normal(size=(400, 3))
    u = rng.uniform(-1.0, 1.0, size=(400, 2))
    x_next = model.exact(x, u, 0.3, p)
    mid = x[:, 2] + 0.5 * (x_next[:, 2] - x[:, 2])
    chord = x_next[:, :2] - x[:, :2]
    lateral = chord[:, 0] * np.sin(mid) - chord[:, 1] * np.cos(mid)
    assert np.max(np.abs(lateral)) <= 1e-12


def test_heading_wrap_keeps_motion_continuous():
    n_steps, dt, w = 2000, 0.01, 1.0  # 20 s at 1 rad/s
    for method in ('exact', 'rk4'):
        states = rollout('unicycle', X0, np.tile([0.5, w], (n_steps, 1)), dt, method=method)
        heading = states[:, 2]
        assert np.all(heading > -math.pi) and np.all(heading <= math.pi)
        # From 2.9 rad to 22.9 rad: crossing pi, 3 pi, 5 pi and 7 pi.
        assert np.sum(np.abs(np.diff(heading)) > math.pi) == 4
        unwrapped = np.unwrap(heading)
        np.testing.assert_allclose(unwrapped, X0[2] + w * dt * np.arange(n_steps + 1),
                                   rtol=0, atol=1e-12)
        # Positions show no jump at the wraps: every step moves v dt (chord of the arc).
        steps = np.hypot(np.diff(states[:, 0]), np.diff(states[:, 1]))
        np.testing.assert_allclose(steps, 2 * 0.5 / w * math.sin(w * dt / 2), rtol=1e-9)


def test_wrap_angle_interval():
    assert wrap_angle(math.pi) == math.pi
    assert wrap_angle(-math.pi) == math.pi
    assert wrap_angle(3 * math.pi) == pytest.approx(math.pi)
    assert wrap_angle(-3 * math.pi / 2) == pytest.approx(math.pi / 2)
    assert wrap_angle(0.25) == 0.25
    # Just above pi, (pi - theta) mod 2pi rounds up to 2pi: the result must still be +pi.
    just_above = math.nextafter(math.pi, 4.0)
    assert wrap_angle(just_above) == math.pi
    assert wrap_angle(np.array([just_above]))[0] == math.pi
    x = step('unicycle', [0.0, 0.0, math.pi], [0.0, 4.440892098500626e-16], 1.0, method='exact')
    assert x[2] == math.pi
    values = np.linspace(-20, 20, 1001)
    wrapped = wrap_angle(values)
    assert np.all(wrapped > -math.pi) and np.all(wrapped <= math.pi)
    np.testing.assert_allclose(np.cos(wrapped), np.cos(values), atol=1e-13)
    np.testing.assert_allclose(np.sin(wrapped), np.sin(values), atol=1e-13)


def test_registry_labels_and_units():
    expected = {
        'unicycle': (('x', 'y', 'theta'), ('v', 'omega'), ('m/s', 'rad/s')),
        'diff_drive': (('x', 'y', 'theta'), ('omega_r', 'omega_l'), ('rad/s', 'rad/s')),
        'bicycle': (('x', 'y', 'theta'), ('v', 'phi'), ('m/s', 'rad')),
        'unicycle_dynamic': (('x', 'y', 'theta', 'v'), ('omega', 'a'), ('rad/s', 'm/s^2')),
        'double_integrator': (('x', 'y', 'v_x', 'v_y'), ('a_x', 'a_y'), ('m/s^2', 'm/s^2')),
    }
    assert set(MODELS) == set(expected)
    for name, (states, inputs, input_units) in expected.items():
        model = MODELS[name]
        assert model.state_names == states and model.input_names == inputs
        assert model.input_units == input_units
        assert len(model.state_units) == len(states)
        assert model.exact is not None  # every registered model has its closed form
        assert model.heading_index == (None if name == 'double_integrator' else 2)
    assert MODELS['diff_drive'].param_defaults == {'wheel_radius': R_WHEEL,
                                                   'wheel_separation': L_TRACK}
    assert MODELS['bicycle'].param_defaults == {'wheelbase': L_BASE}


def test_body_velocity():
    p_dd = {'wheel_radius': R_WHEEL, 'wheel_separation': L_TRACK}
    x3 = np.array([0.0, 0.0, 1.0])
    assert [float(c) for c in body_velocity('unicycle', x3, [0.5, -0.2], None)] == \
        [0.5, 0.0, -0.2]
    vx, vy, wz = body_velocity('diff_drive', x3, [16.0, 12.0], p_dd)
    assert float(vx) == pytest.approx(R_WHEEL * 14.0) and float(vy) == 0.0
    assert float(wz) == pytest.approx(R_WHEEL * 4.0 / L_TRACK)
    vx, _, wz = body_velocity('bicycle', x3, [0.6, 0.25], None)
    assert float(wz) == pytest.approx(0.6 * math.tan(0.25) / L_BASE)
    vx, _, wz = body_velocity('unicycle_dynamic', [0, 0, 1, 0.7], [0.3, 2.0], None)
    assert (float(vx), float(wz)) == (0.7, 0.3)
    vx, vy, wz = body_velocity('double_integrator', [0, 0, 0.3, -0.4], [1, 1], None)
    assert (float(vx), float(vy), float(wz)) == (0.3, -0.4, 0.0)


@pytest.mark.parametrize('name', list(MODELS))
def test_body_velocity_of_one_robot_is_its_row_of_a_batch(name):
    # One state against the same state in a batch of 200, sign of zero included.
    model = MODELS[name]
    p = resolve_params(model, None)
    rng = np.random.default_rng(7)
    special = [0.0, -0.0, 1e-300, -2.5, 3.0]
    xs, us = [], []
    for _ in range(200):
        x = rng.normal(size=model.n_states).tolist()
        u = rng.normal(size=model.n_inputs).tolist()
        if name == 'bicycle':
            u[1] = float(np.clip(u[1], -1.5, 1.5))
        if _ % 10 == 0:
            x = [special[(_ // 10 + i) % 5] for i in range(model.n_states)]
            u = [special[(_ // 10 + 2 + i) % 5] for i in range(model.n_inputs)]
        xs.append(x)
        us.append(u)
    batch = np.column_stack(body_velocity(model, np.array(xs), np.array(us), p))
    for x, u, row in zip(xs, us, batch):
        got = [float(c) for c in body_velocity(name, np.array(x), np.array(u), p)]
        assert [c.hex() for c in got] == [float(c).hex() for c in row]
    with pytest.raises(CoreError):
        body_velocity('tank', [0.0] * 3, [0.0] * 2, p)


def test_counting_rhs_counts_the_evaluations_of_each_method():
    # Per held step: Euler evaluates f once, the midpoint rule twice, RK4 four times; the
    # counted model integrates to the same bits as the registry's.
    model = get_model('unicycle')
    controls = np.tile([0.4, 0.7], (25, 1))
    for method, per_step in (('euler', 1), ('midpoint', 2), ('rk4', 4)):
        counted = dataclasses.replace(model, f=CountingRhs(model.f))
        states = rollout(counted, np.array([0.1, -0.2, 0.3]), controls, 0.02, method=method)
        assert counted.f.calls == per_step * len(controls), method
        plain = rollout(model, np.array([0.1, -0.2, 0.3]), controls, 0.02, method=method)
        assert states.tobytes() == plain.tobytes()
