"""
Time-varying systems x' = f(t, x, u, p): the integrators evaluate each stage at its own time.

Independent truths: the chapter's Algorithms 1.1 to 1.4 typed in below exactly as printed
(h(x, t), its own loop over the time grid), the closed form of the chapter's IVP
x' = x sin^2 t, x(0) = 1: x(t) = exp((t - sin t cos t) / 2), and x' = -2 t x with
x(t) = x(t0) exp(t0^2 - t^2) from any t0.
"""

import math

import numpy as np
import pytest
from robodyn_ros.core import CoreError, Model, rollout, Simulator, step

T0, TF, DT = 0.0, 10.0, 0.5  # the chapter's grid


# --- the chapter's code, as printed ------------------------------------------------------

def h(x, t):
    """Right-hand side of the chapter's IVP (Algorithm 1.1)."""
    return x * np.sin(t) ** 2


def chapter_integrate(h, x0, t, method):
    """Algorithm 1.1's integrate loop."""
    x = np.zeros((t.size, x0.size))
    x[0] = x0
    for i in range(t.size - 1):
        dt = t[i + 1] - t[i]
        x[i + 1] = method(h, x[i], t[i], dt)
    return x


def chapter_euler(h, x, t, dt):
    """Algorithm 1.2."""
    return x + dt * h(x, t)


def chapter_midpoint(h, x, t, dt):
    """Algorithm 1.3."""
    t_mid = t + dt / 2
    x_mid = x + (dt / 2) * h(x, t)
    return x + dt * h(x_mid, t_mid)


def chapter_rk4(h, x, t, dt):
    """Algorithm 1.4."""
    k1 = h(x, t)
    k2 = h(x + (dt / 2) * k1, t + dt / 2)
    k3 = h(x + (dt / 2) * k2, t + dt / 2)
    k4 = h(x + dt * k3, t + dt)
    return x + (dt / 6) * (k1 + 2 * k2 + 2 * k3 + k4)


CHAPTER = {'euler': chapter_euler, 'midpoint': chapter_midpoint, 'rk4': chapter_rk4}
ORDERS = {'euler': 1.0, 'midpoint': 2.0, 'rk4': 4.0}


def x_true(t):
    """Return the closed form of the chapter's IVP from x(0) = 1."""
    return np.exp((t - np.sin(t) * np.cos(t)) / 2)


# The chapter's IVP written as it stands: x' = x sin^2(t), no state augmentation.
IVP = Model.ode(lambda t, x, u, p: x * np.sin(t) ** 2, name='chapter_ivp')


@pytest.mark.parametrize('method', sorted(CHAPTER))
def test_chapter_ivp_matches_the_chapters_algorithms(method):
    t = np.arange(T0, TF + DT, DT)
    expected = chapter_integrate(h, np.array([1.0]), t, CHAPTER[method])
    states = rollout(IVP, [1.0], np.zeros((t.size - 1, 0)), DT, method=method, t0=T0)
    # The same arithmetic up to the order of a few additions (t0 + k dt vs the grid).
    np.testing.assert_allclose(states, expected, rtol=1e-13, atol=0)
    # Figure 1.7 at dt = 0.5: Euler far below the truth at t = 10, RK4 within 0.3 %.
    final_error = abs(states[-1, 0] - x_true(TF)) / x_true(TF)
    assert final_error == pytest.approx({'euler': 0.529, 'midpoint': 0.116, 'rk4': 0.00195}
                                        [method], rel=0.01)


@pytest.mark.parametrize('method', sorted(ORDERS))
def test_chapter_ivp_convergence_order(method):
    errors = []
    for k in range(7):
        dt = DT / 2 ** k
        n = round(TF / dt)
        states = rollout(IVP, [1.0], np.zeros((n, 0)), dt, method=method)
        errors.append(abs(states[-1, 0] - x_true(TF)))
    orders = [math.log2(a / b) for a, b in zip(errors, errors[1:])]
    assert orders[-1] == pytest.approx(ORDERS[method], abs=0.05), orders


@pytest.mark.parametrize('method, offsets', [('euler', [0.0]), ('midpoint', [0.0, 0.5]),
                                             ('rk4', [0.0, 0.5, 0.5, 1.0])])
def test_stage_times(method, offsets):
    seen = []

    def f(t, x, u, p):
        seen.append(t)
        return np.zeros_like(x)

    model = Model.ode(f)
    step(model, [1.0], [], 0.2, method=method, t=3.0)
    assert seen == pytest.approx([3.0 + 0.2 * c for c in offsets], abs=1e-15)
    seen.clear()
    rollout(model, [1.0], np.zeros((3, 0)), 0.2, method=method, t0=1.0)
    assert seen == pytest.approx([1.0 + 0.2 * (k + c) for k in range(3) for c in offsets],
                                 abs=1e-15)


def test_time_varying_batch_with_inputs_from_any_t0():
    # x' = -2 t x + u, u = 0: x(t) = x(t0) exp(t0^2 - t^2); a shared input column.
    model = Model(name='gauss', state_names=('x',), state_units=('1',), input_names=('u',),
                  input_units=('1/s',), param_defaults={},
                  f=lambda t, x, u, p: -2.0 * t * x + u, time_varying=True)
    x0 = np.array([[1.0], [-2.0], [0.5]])
    t0, t_end = 0.7, 2.2
    errors = []
    for dt in (0.02, 0.01):
        n = round((t_end - t0) / dt)
        states = rollout(model, x0, np.zeros((n, 1)), dt, method='rk4', t0=t0)
        truth = x0[:, 0] * math.exp(t0 ** 2 - t_end ** 2)
        errors.append(np.max(np.abs(states[:, -1, 0] - truth) / np.abs(truth)))
    assert errors[1] < 1e-7
    assert math.log2(errors[0] / errors[1]) == pytest.approx(4.0, abs=0.1)
    for b in range(3):  # the vectorisation contract holds for time-varying models too
        np.testing.assert_array_equal(
            states[b], rollout(model, x0[b], np.zeros((n, 1)), dt, method='rk4', t0=t0))
    # A constant input u = 1 from x = 0 at t0 = 0: x' = 1 - 2 t x, checked against the
    # chapter-style RK4 written above (Algorithm 1.4 with h(x, t) = 1 - 2 t x).
    one = rollout(model, [0.0], np.ones((n, 1)), dt, method='rk4')
    grid = np.arange(n + 1) * dt
    expected = chapter_integrate(lambda x, t: 1.0 - 2.0 * t * x, np.array([0.0]), grid,
                                 chapter_rk4)
    np.testing.assert_allclose(one, expected, rtol=1e-13, atol=1e-16)


def test_simulator_keeps_the_time_of_a_time_varying_model():
    sim = Simulator(IVP, method='rk4', x0=[1.0])
    for _ in range(20):
        sim.step([], DT)
    assert sim.time == pytest.approx(TF)
    expected = chapter_integrate(h, np.array([1.0]), np.arange(T0, TF + DT, DT), chapter_rk4)
    assert sim.state[0] == pytest.approx(expected[-1, 0], rel=1e-13)
    sim.reset([1.0])
    assert sim.time == 0.0 and sim.ticks == 0


def test_time_varying_exact_gets_the_start_time():
    # x' = cos t, exact step x + sin(t + dt) - sin t.
    model = Model.ode(lambda t, x, u, p: np.cos(t) + 0 * x,
                      exact=lambda t, x, u, dt, p: x + math.sin(t + dt) - math.sin(t))
    states = rollout(model, [0.0], np.zeros((40, 0)), 0.25, method='exact', t0=0.3)
    np.testing.assert_allclose(states[:, 0], np.sin(0.3 + 0.25 * np.arange(41)) - math.sin(0.3),
                               rtol=0, atol=1e-14)


def test_autonomous_models_are_called_without_time():
    calls = []

    def f(x, u, p):
        calls.append(len((x, u, p)))
        return -x

    model = Model.ode(f, time_varying=False)
    assert step(model, [1.0], [], 0.1, method='rk4', t=5.0)[0] == pytest.approx(
        1 - 0.1 + 0.1 ** 2 / 2 - 0.1 ** 3 / 6 + 0.1 ** 4 / 24, abs=1e-15)
    assert calls == [3] * 4


@pytest.mark.parametrize('bad', [math.nan, math.inf, 'now', True])
def test_bad_start_times_are_refused(bad):
    with pytest.raises(CoreError, match='t must be'):
        step(IVP, [1.0], [], 0.1, t=bad)
    with pytest.raises(CoreError, match='t0 must be'):
        rollout(IVP, [1.0], np.zeros((2, 0)), 0.1, t0=bad)
