"""
Exact zero-order-hold steps of the extended unicycle and the double integrator.

Truth: the step's integral written in closed form, evaluated in 110-digit decimal arithmetic
(sin and cos by their Taylor series, below), where the divisions by omega and omega^2 that
cancel in double precision lose nothing that matters:

    dx = ((v0 + a dt) sin th1 - v0 sin th0) / w + a (cos th1 - cos th0) / w^2,
    dy = (v0 cos th0 - (v0 + a dt) cos th1) / w + a (sin th1 - sin th0) / w^2,

th1 = th0 + w dt (to first order in w for |w dt| < 1e-30, where it would cancel). The core
must agree to a few units of double rounding of the step's scale |x0| + |v0| dt + |a| dt^2, also at
omega -> 0, a -> 0, both, v crossing zero within the step and large omega dt.
"""

from decimal import Decimal, localcontext
import math

import numpy as np
import pytest
from robodyn_ros.core import (
    default_integrator, get_model, integrator_names, rollout, Simulator, step)

EPS = np.finfo(float).eps


def decimal_sin_cos(x):
    """Return (sin x, cos x) of a Decimal by their Taylor series (110 digits)."""
    sin, term, n = Decimal(0), x, 1
    while abs(term) > Decimal(10) ** -108:
        sin += term
        term = -term * x * x / ((n + 1) * (n + 2))
        n += 2
    cos, term, n = Decimal(0), Decimal(1), 0
    while abs(term) > Decimal(10) ** -108:
        cos += term
        term = -term * x * x / ((n + 1) * (n + 2))
        n += 2
    return sin, cos


def reference_step(state, omega, accel, dt):
    """Return (x, y) after dt of the extended unicycle, in 110-digit arithmetic."""
    with localcontext() as ctx:
        ctx.prec = 110
        x, y, th, v, w, a, h = (Decimal(float(c)) for c in (*state, omega, accel, dt))
        s0, c0 = decimal_sin_cos(th)
        if abs(w * h) < Decimal(10) ** -30:
            # The closed form below would cancel 2 log10(1 / w dt) digits; to first order in
            # w instead (the omitted w^2 terms are below 1e-60 relative).
            d = v * h + a * h * h / 2
            turn = w * (v * h * h / 2 + a * h * h * h / 3)
            return float(x + d * c0 - turn * s0), float(y + d * s0 + turn * c0)
        s1, c1 = decimal_sin_cos(th + w * h)
        dx = ((v + a * h) * s1 - v * s0) / w + a * (c1 - c0) / (w * w)
        dy = (v * c0 - (v + a * h) * c1) / w + a * (s1 - s0) / (w * w)
        return float(x + dx), float(y + dy)


# (x, y, theta, v), (omega, a), dt
CASES = {
    'omega exactly 0': ((0.3, -1.2, 0.7, 0.8), (0.0, 0.6), 0.1),
    'omega 1e-300': ((0.3, -1.2, 0.7, 0.8), (1e-300, 0.6), 0.1),
    'omega 1e-9': ((0.3, -1.2, 0.7, 0.8), (1e-9, -0.6), 0.1),
    'omega 1e-4': ((0.3, -1.2, 0.7, 0.8), (-1e-4, 0.6), 0.5),
    'a exactly 0': ((0.3, -1.2, 0.7, 0.8), (0.9, 0.0), 0.1),
    'a 1e-12': ((0.3, -1.2, 0.7, 0.8), (0.9, 1e-12), 0.1),
    'both 0': ((0.3, -1.2, 0.7, 0.8), (0.0, 0.0), 0.1),
    'both tiny': ((0.3, -1.2, 0.7, 0.8), (3e-11, -2e-13), 0.1),
    'v crossing zero mid-step': ((0.3, -1.2, 0.7, -0.05), (0.4, 1.0), 0.1),
    'v crossing zero, turning fast': ((0.0, 0.0, -2.0, 1.0), (2.5, -4.0), 0.5),
    'v from 0': ((0.0, 0.0, 3.1, 0.0), (-0.7, 2.0), 0.2),
    'series edge below': ((0.1, 0.2, 0.3, 1.0), (2.999999, 1.0), 1.0),
    'series edge above': ((0.1, 0.2, 0.3, 1.0), (3.000001, 1.0), 1.0),
    'large omega dt': ((0.1, 0.2, 0.3, 1.0), (40.0, 1.0), 1.0),
    'large dt, slow': ((5.0, -3.0, -3.1, -0.2), (0.05, 0.01), 30.0),
}


def scale_of(state, u, dt):
    """Return |x0| + |y0| + |v0| dt + |a| dt^2, the size the error is measured against."""
    return abs(state[0]) + abs(state[1]) + abs(state[3]) * dt + abs(u[1]) * dt * dt


@pytest.mark.parametrize('case', sorted(CASES))
def test_unicycle_dynamic_exact_against_high_precision(case):
    state, u, dt = CASES[case]
    truth = reference_step(state, *u, dt)
    tol = 4 * EPS * scale_of(state, u, dt)
    single = step('unicycle_dynamic', state, u, dt, method='exact')  # plain floats
    batch = step('unicycle_dynamic', np.array([state] * 2), u, dt, method='exact')  # arrays
    for got in (single, batch[0]):
        assert abs(got[0] - truth[0]) <= tol and abs(got[1] - truth[1]) <= tol, \
            (got[:2] - truth, tol)
        assert got[3] == state[3] + u[1] * dt
        heading = state[2] + u[0] * dt
        assert got[2] == pytest.approx(math.remainder(heading, 2 * math.pi),
                                       abs=4 * EPS * max(1.0, abs(heading)))


def test_unicycle_dynamic_exact_on_random_steps():
    rng = np.random.default_rng(21)
    n = 300
    states = np.column_stack([rng.normal(size=n), rng.normal(size=n),
                              rng.uniform(-math.pi, math.pi, n), rng.uniform(-2, 2, n)])
    omega = rng.choice([-1, 1], n) * 10 ** rng.uniform(-12, 1.2, n)
    accel = rng.choice([-1, 1], n) * 10 ** rng.uniform(-12, 0.7, n)
    dt = 10 ** rng.uniform(-3, 0.3, n)
    worst = 0.0
    for k in range(n):
        u = (omega[k], accel[k])
        got = step('unicycle_dynamic', states[k], u, dt[k], method='exact')
        truth = reference_step(states[k], *u, dt[k])
        err = max(abs(got[0] - truth[0]), abs(got[1] - truth[1]))
        worst = max(worst, err / (EPS * scale_of(states[k], u, dt[k])))
    assert worst <= 4.0


def test_unicycle_dynamic_exact_at_zero_acceleration_is_the_arc():
    rng = np.random.default_rng(5)
    x = rng.normal(size=(200, 4))
    u = np.column_stack([rng.uniform(-2, 2, 200), np.zeros(200)])
    dyn = step('unicycle_dynamic', x, u, 0.3, method='exact')
    arc = step('unicycle', x[:, :3], np.column_stack([x[:, 3], u[:, 0]]), 0.3, method='exact')
    np.testing.assert_allclose(dyn[:, :3], arc, rtol=0, atol=8 * EPS * 4)
    np.testing.assert_array_equal(dyn[:, 3], x[:, 3])


def test_rk4_converges_to_the_exact_step_at_fourth_order():
    x0, u = (0.3, -1.2, 0.7, -0.2), (0.8, 0.5)
    exact = rollout('unicycle_dynamic', x0, np.tile(u, (10, 1)), 0.2, method='exact')[-1]
    errors = []
    for k in (1, 2):  # dt = 0.2 / 4, 0.2 / 8
        n = 10 * 4 * k
        rk4 = rollout('unicycle_dynamic', x0, np.tile(u, (n, 1)), 2.0 / n, method='rk4')[-1]
        errors.append(np.max(np.abs(rk4[:2] - exact[:2])))
    assert errors[1] < 1e-7
    assert math.log2(errors[0] / errors[1]) == pytest.approx(4.0, abs=0.1)


def test_double_integrator_exact_is_the_polynomial():
    rng = np.random.default_rng(6)
    x = rng.normal(size=(50, 4))
    u = rng.normal(size=(50, 2))
    dt = 0.7
    got = step('double_integrator', x, u, dt, method='exact')
    expected = np.column_stack([x[:, 0] + x[:, 2] * dt + u[:, 0] * dt ** 2 / 2,
                                x[:, 1] + x[:, 3] * dt + u[:, 1] * dt ** 2 / 2,
                                x[:, 2] + u[:, 0] * dt, x[:, 3] + u[:, 1] * dt])
    np.testing.assert_allclose(got, expected, rtol=0, atol=8 * EPS)
    for b in range(3):
        np.testing.assert_allclose(step('double_integrator', x[b], u[b], dt, method='exact'),
                                   expected[b], rtol=0, atol=8 * EPS)
    # RK4 is exact on a quadratic as well: the two agree to rounding.
    np.testing.assert_allclose(step('double_integrator', x, u, dt, method='rk4'), expected,
                               rtol=0, atol=16 * EPS)


@pytest.mark.parametrize('name', ['unicycle_dynamic', 'double_integrator'])
def test_auto_picks_the_exact_discretisation(name):
    assert default_integrator(name) == 'exact'
    assert integrator_names(name)[0] == 'exact'
    assert get_model(name).exact is not None
    sim = Simulator(name)
    assert sim.method == 'exact'


def test_simulator_and_rollout_agree_on_the_exact_step():
    controls = np.array([[0.8, 0.5], [-0.3, -1.0], [0.0, 0.0], [1e-8, 2.0]] * 5)
    x0 = (0.3, -1.2, 0.7, -0.2)
    states = rollout('unicycle_dynamic', x0, controls, 0.1)
    sim = Simulator('unicycle_dynamic', x0=x0)
    for k, u in enumerate(controls):
        result = sim.step(u, 0.1)
        np.testing.assert_allclose(result.state, states[k + 1], rtol=0, atol=16 * EPS)
