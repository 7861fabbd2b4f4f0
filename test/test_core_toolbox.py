"""
The modeling toolbox for a user's own model, against closed forms written here.

A Dubins car with the defaults and its circle; the checks a wrong f, shape or parameter
meets; outputs y = h(x, u); control functions u(t) / u(t, x) sampled inside the step;
odeint; LinearModel's zero-order hold and nth_order's companion form.
"""

import math

import numpy as np
import pytest
from robodyn_ros.core import (
    CoreError, InputLimits, LinearModel, Model, nth_order, rollout, stack_like,
    step)
from robodyn_ros.core.linear import expm

SPEED, DT, N = 1.0, 0.1, 100  # [m/s], [s], steps


def dubins_f(x, u, p):
    theta = x[..., 2]
    return stack_like(x, p['speed'] * np.cos(theta), p['speed'] * np.sin(theta), u[..., 0])


DUBINS = Model('dubins', ('x', 'y', 'theta'), input_names=('omega',), f=dubins_f,
               param_defaults={'speed': SPEED}, param_domains={'speed': (0.0, math.inf)},
               heading_index=2)


def circle(t, w, s=SPEED):
    """Dubins car from the origin heading along x: the circle of radius s / w."""
    return np.array([s / w * math.sin(w * t), s / w * (1 - math.cos(w * t))])


def test_defaults_and_a_user_model_with_limits():
    assert DUBINS.state_units == ('1', '1', '1') and DUBINS.input_units == ('1',)
    assert DUBINS.input_domain == ((-math.inf, math.inf),)
    # omega = 2 rad/s clipped to 1: the circle of radius 1 m, batch and single alike.
    limited = rollout(DUBINS, np.zeros((3, 3)), np.full((N, 1), 2.0), DT,
                      limits=InputLimits.symmetric((1.0,)))
    assert np.abs(limited[:, -1, :2] - circle(N * DT, 1.0)).max() < 1e-7
    single = rollout(DUBINS, np.zeros(3), np.full((N, 1), 0.5), DT, {'speed': 2.0})
    assert np.abs(single[-1, :2] - circle(N * DT, 0.5, 2.0)).max() < 1e-6


@pytest.mark.parametrize('kwargs, pattern', [
    ({'state_units': ('m',)}, r'state_units must have 3 entries \(one per state: x, y, theta\)'),
    ({'input_domain': ((0, 1), (0, 1))}, 'input_domain must have 1 entries'),
    ({'heading_index': 3}, r'heading_index must be in \[0, 3\)'),
    ({'param_defaults': {'speed': -1.0}}, r"'speed' = -1.0 .* open interval \(0, inf\)"),
    ({'f': None}, 'needs a callable f'),
])
def test_bad_model_definitions_are_refused(kwargs, pattern):
    fields = {'name': 'dubins', 'state_names': ('x', 'y', 'theta'), 'input_names': ('omega',),
              'f': dubins_f, 'param_defaults': {'speed': 1.0},
              'param_domains': {'speed': (0.0, math.inf)}}
    with pytest.raises(CoreError, match=pattern):
        Model(**{**fields, **kwargs})


def test_parameters_outside_their_domain_are_refused():
    for call in (lambda: rollout(DUBINS, np.zeros(3), np.zeros((2, 1)), DT, {'speed': -1}),
                 lambda: step(DUBINS, np.zeros(3), [0.0], DT, {'speed': 0.0})):
        with pytest.raises(CoreError, match=r"parameter 'speed' .* \(0, inf\)"):
            call()


@pytest.mark.parametrize('f, got, single_ok', [
    (lambda x, u, p: np.array([x[..., 1], -x[..., 0]]), r'got \(2, 5\)', True),  # (n, B)
    (lambda x, u, p: np.array([x[..., 1], -1.0]), 'failed on a state of shape', True),
    (lambda x, u, p: x[..., :1], r'got \(5, 1\)', False),
])
def test_a_batch_unsafe_f_is_named_with_the_expected_shape(f, got, single_ok):
    model = Model('oscillator', ('x', 'v'), f=f)
    for method in ('rk4', 'euler'):
        with pytest.raises(CoreError, match=r'must return shape \(5, 2\).*' + got + '|'
                           + got + r'.*must return shape \(5, 2\)'):
            rollout(model, np.ones((5, 2)), np.zeros((3, 0)), 0.1, method=method)
    if single_ok:  # np.array([...]) of components is right for one state
        assert rollout(model, [1.0, 0.0], np.zeros((3, 0)), 0.1).shape == (4, 2)


def test_outputs_beside_states():
    # y = (range, bearing) of the origin seen from the car; the applied (clipped) input too.
    model = Model('dubins_h', DUBINS.state_names, input_names=('omega',), f=dubins_f,
                  param_defaults={'speed': 1.0}, h=lambda x, u, p: stack_like(
                      x, np.hypot(x[..., 0], x[..., 1]), u[..., 0]))
    states, y = rollout(model, np.zeros((2, 3)), np.full((N, 1), 2.0), DT,
                        limits=InputLimits.symmetric((1.0,)), outputs=True)
    assert y.shape == (2, N + 1, 2)
    np.testing.assert_array_equal(y[..., 0], np.hypot(states[..., 0], states[..., 1]))
    assert (y[..., 1] == 1.0).all()
    # Without h, y = x.
    states, y = rollout(DUBINS, np.zeros(3), np.full((5, 1), 0.3), DT, outputs=True)
    np.testing.assert_array_equal(states, y)


def test_control_function_bicycle_matches_odeint():
    odeint = pytest.importorskip('scipy.integrate', reason='scipy is not installed').odeint
    base, t = 0.33, np.linspace(0.0, 10.0, 1001)

    def rhs(time, q):
        phi = 0.3 * math.sin(time)
        return [math.cos(q[2]), math.sin(q[2]), math.tan(phi) / base]

    truth = odeint(rhs, [0.0, 0.0, 0.0], t, tfirst=True, rtol=1e-13, atol=1e-13)

    def u(time):
        return np.array([1.0, 0.3 * np.sin(time)])

    def error(states):
        return np.hypot(*(states[:, :2] - truth[:, :2]).T).max()

    assert error(rollout('bicycle', np.zeros(3), u, 0.01, n_steps=1000, method='rk4')) < 1e-7
    for method in ('lsoda', 'odeint', 'rk45'):
        for rtol in (1e-6, 1e-10):
            states = rollout('bicycle', np.zeros(3), u, 0.01, n_steps=1000, method=method,
                             rtol=rtol, atol=rtol)
            assert error(states) < 100 * rtol
    # Held over each step (the input at the step's start), the same path is ~1e-2 m off.
    held = rollout('bicycle', np.zeros(3), np.array([u(s) for s in t[:-1]]), 0.01,
                   method='rk4')
    assert error(held) > 1e-3


def test_rk4_samples_the_input_inside_the_step():
    # x' = u(t) = t^2: x = t^3 / 3; RK4's Simpson weights integrate t^2 exactly.
    model = Model('integrator', ('x',), input_names=('u',), f=lambda x, u, p: u + 0.0 * x)
    states = rollout(model, [0.0], lambda t: np.array([t * t]), 0.5, n_steps=8, method='rk4')
    assert states[-1, 0] == pytest.approx(4.0 ** 3 / 3, rel=1e-14)
    # Feedback u(t, x) = -2 x: x = e^(-2 t), fourth order.
    errors = [abs(rollout(model, [1.0], lambda t, x: -2.0 * x, 1.0 / n, n_steps=n)[-1, 0]
                  - math.exp(-2.0)) for n in (20, 40)]
    assert math.log2(errors[0] / errors[1]) == pytest.approx(4.0, abs=0.1)
    # Bounds clip each sample: u = -2 x clipped to |u| <= 1 from x = 3 is x' = -1 until x = 0.5.
    clipped = rollout(model, [3.0], lambda t, x: -2.0 * x, 0.01, n_steps=100,
                      limits=InputLimits.symmetric((1.0,)))
    assert clipped[-1, 0] == pytest.approx(2.0, abs=1e-12)


@pytest.mark.parametrize('kwargs, pattern', [
    ({'n_steps': None}, 'needs n_steps'),
    ({'n_steps': 3, 'method': 'exact'}, "'exact' holds the input"),
    ({'n_steps': 3, 'limits': InputLimits.symmetric((1.0,), (1.0,))}, 'rate limits need'),
])
def test_control_function_misuse(kwargs, pattern):
    with pytest.raises(CoreError, match=pattern):
        rollout(DUBINS, np.zeros(3), lambda t: [0.0], DT, **kwargs)
    with pytest.raises(CoreError, match=r'shape \(1,\)'):
        rollout(DUBINS, np.zeros(3), lambda t: [0.0, 1.0], DT, n_steps=2)
    with pytest.raises(CoreError, match='n_steps is for a control function'):
        rollout(DUBINS, np.zeros(3), np.zeros((2, 1)), DT, n_steps=2)


def test_odeint_solves_the_horizon_once():
    pytest.importorskip('scipy.integrate', reason='scipy is not installed')
    calls = []

    def f(t, x, u, p):
        calls.append(t)
        return x * np.sin(t) ** 2

    ivp = Model.ode(f)
    x10 = math.exp((10.0 - math.sin(10.0) * math.cos(10.0)) / 2)
    states = rollout(ivp, [1.0], np.zeros((200, 0)), 0.05, method='odeint')
    t = 0.05 * np.arange(201)
    np.testing.assert_allclose(states[:, 0], np.exp((t - np.sin(t) * np.cos(t)) / 2),
                               rtol=1e-8)
    assert abs(states[-1, 0] - x10) / x10 < 1e-8
    one_solve = len(calls)
    step(ivp, [1.0], np.zeros(0), 0.05, method='odeint')
    assert one_solve < 200 * (len(calls) - one_solve)  # fewer than one restart per sample


def test_expm_against_scipy_and_a_rotation():
    linalg = pytest.importorskip('scipy.linalg', reason='scipy is not installed')
    rng = np.random.default_rng(3)
    for scale in (0.1, 1.0, 30.0):
        a = scale * rng.normal(size=(5, 5))
        ref = linalg.expm(a)
        assert np.abs(expm(a) - ref).max() / np.abs(ref).max() < 1e-12
    w = 2.5
    np.testing.assert_allclose(expm([[0.0, -w], [w, 0.0]]),
                               [[math.cos(w), -math.sin(w)], [math.sin(w), math.cos(w)]],
                               rtol=0, atol=1e-15)


def test_mass_spring_damper_zero_order_hold_is_exact():
    m, c, k, force = 2.0, 0.8, 8.0, 3.0  # [kg], [N s/m], [N/m], [N]
    msd = nth_order((k / m, c / m), 1.0 / m, variable='x', unit='m', input_unit='N')
    np.testing.assert_array_equal(msd.A, [[-c / m, -k / m], [1.0, 0.0]])  # eq. 1.4's matrix
    assert msd.state_names == ("x'", 'x') and msd.state_units == ('m/s', 'm')
    t = 0.05 * np.arange(201)
    states, y = rollout(msd, np.zeros(2), np.full((200, 1), force), 0.05, outputs=True)
    zeta_w = c / (2 * m)
    w_d = math.sqrt(k / m - zeta_w ** 2)
    x = force / k * (1 - np.exp(-zeta_w * t) * (np.cos(w_d * t) + zeta_w / w_d
                                                * np.sin(w_d * t)))
    assert np.abs(y[:, 0] - x).max() < 1e-14
    np.testing.assert_array_equal(y[:, 0], states[:, 1])


def test_linear_model_double_integrator_and_shapes():
    # Example 1.1.3 (x = (s, s'), u = F, m = 2 kg) against the registry's exact polynomial.
    lin = LinearModel([[0.0, 1.0], [0.0, 0.0]], [0.0, 0.5])
    u = np.random.default_rng(5).normal(size=(30, 1))
    states = rollout(lin, np.array([[0.3, -0.2]] * 4), u, 0.1)
    planar = rollout('double_integrator', [0.3, 0.0, -0.2, 0.0],
                     np.hstack([0.5 * u, np.zeros_like(u)]), 0.1)
    assert np.abs(states[:, :, 0] - planar[:, 0]).max() < 1e-14
    assert np.abs(states[:, :, 1] - planar[:, 2]).max() < 1e-14
    for args, pattern in ((([[1.0, 2.0]], [1.0]), r'A must be square'),
                          (([[0.0]], [[1.0], [2.0]]), r'B must have shape \(1, m\)'),
                          (([[0.0]], [1.0], [[1.0, 2.0]]), r'C must have shape \(q, 1\)')):
        with pytest.raises(CoreError, match=pattern):
            LinearModel(*args)
