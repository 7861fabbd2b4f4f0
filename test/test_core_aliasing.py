"""
Integrators whatever ``f`` returns, and the clear errors of the checked entry points.

A model function may return a fresh array, one of its arguments (the state or the input it
was given) or a shared constant: every integrator gives the textbook value and never writes
into an array it did not allocate (the caller's state, input or controls, or f's constant).
Expected values are the closed forms of x' = u and x' = x over one step, written out per
method (Euler 1 + h, midpoint 1 + h + h^2/2, RK4 the degree-4 Taylor polynomial of e^h).
"""

import math

import numpy as np
import pytest
from robodyn_ros.core import (
    CoreError, euler, midpoint, Model, rk4, rollout, Simulator, step)

H = 0.1  # [s]
# One step of x' = x from x = 1: the method's stability polynomial at h.
GROWTH = {'euler': 1.0 + H, 'midpoint': 1.0 + H + H ** 2 / 2,
          'rk4': 1.0 + H + H ** 2 / 2 + H ** 3 / 6 + H ** 4 / 24}
INTEGRATOR_FUNCTIONS = {'euler': euler, 'midpoint': midpoint, 'rk4': rk4}


def user_model(f, n_inputs=1):
    """Return a one-state user model with f as its right-hand side."""
    return Model(name='user', state_names=('x',), state_units=('m',),
                 input_names=('u',) * n_inputs, input_units=('m/s',) * n_inputs,
                 param_defaults={}, f=f)


@pytest.mark.parametrize('method', sorted(INTEGRATOR_FUNCTIONS))
def test_f_returning_its_input_array(method):
    x, u = np.array([1.0]), np.array([1.0])
    x_next = INTEGRATOR_FUNCTIONS[method](lambda x, u, p: u, x, u, H, None)
    # x' = u = 1: every method is exact, x(h) = 1 + h.
    assert x_next[0] == pytest.approx(1.0 + H, abs=1e-15)
    assert u[0] == 1.0 and x[0] == 1.0  # the caller's arrays untouched
    assert x_next is not u and x_next is not x


@pytest.mark.parametrize('method', sorted(INTEGRATOR_FUNCTIONS))
def test_f_returning_its_state_array(method):
    x = np.array([1.0])
    x_next = INTEGRATOR_FUNCTIONS[method](lambda x, u, p: x, x, None, H, None)
    assert x_next[0] == pytest.approx(GROWTH[method], abs=1e-15)
    assert x[0] == 1.0
    assert x_next is not x


@pytest.mark.parametrize('method', sorted(INTEGRATOR_FUNCTIONS))
def test_f_returning_a_shared_constant(method):
    rate = np.array([2.0])
    x_next = INTEGRATOR_FUNCTIONS[method](lambda x, u, p: rate, np.array([1.0]), None, H, None)
    assert x_next[0] == pytest.approx(1.0 + 2.0 * H, abs=1e-15)
    assert rate[0] == 2.0  # f's constant untouched: a second step gives the same
    again = INTEGRATOR_FUNCTIONS[method](lambda x, u, p: rate, x_next, None, H, None)
    assert again[0] == pytest.approx(1.0 + 4.0 * H, abs=1e-15)


@pytest.mark.parametrize('method', sorted(INTEGRATOR_FUNCTIONS))
def test_aliasing_f_through_step_rollout_and_simulator(method):
    model = user_model(lambda x, u, p: u)
    x, u = np.array([1.0]), np.array([1.0])
    assert step(model, x, u, H, method=method)[0] == pytest.approx(1.0 + H, abs=1e-15)
    assert x[0] == 1.0 and u[0] == 1.0
    controls = np.ones((10, 1))
    states = rollout(model, x, controls, H, method=method)
    np.testing.assert_allclose(states[:, 0], 1.0 + H * np.arange(11), rtol=0, atol=1e-14)
    assert np.all(controls == 1.0)
    growth = user_model(lambda x, u, p: x)
    states = rollout(growth, x, np.ones((10, 1)), H, method=method)
    np.testing.assert_allclose(states[:, 0], GROWTH[method] ** np.arange(11), rtol=1e-14)
    sim = Simulator(growth, method=method, x0=[1.0])
    for _ in range(3):
        sim.step([0.0], H)
    assert sim.state[0] == pytest.approx(GROWTH[method] ** 3, rel=1e-14)


def test_batched_aliasing_f_keeps_the_vectorisation_contract():
    model = user_model(lambda x, u, p: x)
    x0 = np.array([[1.0], [2.0], [-0.5]])
    batch = rollout(model, x0, np.zeros((5, 1)), H, method='rk4')
    for b in range(3):
        np.testing.assert_array_equal(batch[b], rollout(model, x0[b], np.zeros((5, 1)), H,
                                                        method='rk4'))
    np.testing.assert_allclose(batch[:, -1, 0], x0[:, 0] * GROWTH['rk4'] ** 5, rtol=1e-14)


def test_user_exact_returning_its_state_does_not_write_the_callers_array():
    model = Model(name='still', state_names=('x', 'y', 'theta'), state_units=('m', 'm', 'rad'),
                  input_names=('v',), input_units=('m/s',), param_defaults={},
                  f=lambda x, u, p: np.zeros_like(x), exact=lambda x, u, dt, p: x,
                  heading_index=2)
    x = np.array([0.0, 0.0, 4.0])  # heading outside (-pi, pi]: step wraps its result
    x_next = step(model, x, [0.0], H, method='exact')
    assert x_next[2] == pytest.approx(4.0 - 2 * math.pi)
    assert x[2] == 4.0


def test_model_without_inputs_in_rollout_and_step():
    decay = Model(name='decay', state_names=('x',), state_units=('1',), input_names=(),
                  input_units=(), param_defaults={}, f=lambda x, u, p: -x)
    states = rollout(decay, [1.0], np.zeros((4, 0)), H, method='rk4')
    np.testing.assert_allclose(states[:, 0], (1.0 - H + H ** 2 / 2 - H ** 3 / 6 + H ** 4 / 24)
                               ** np.arange(5), rtol=1e-14)
    batch = rollout(decay, [[1.0], [3.0]], np.zeros((4, 0)), H, method='euler')
    np.testing.assert_allclose(batch[:, -1, 0], [0.9 ** 4, 3 * 0.9 ** 4], rtol=1e-14)
    assert step(decay, [1.0], [], H, method='euler')[0] == pytest.approx(0.9)
    with pytest.raises(CoreError, match=r'controls must have shape \(T, 0\)'):
        rollout(decay, [1.0], np.zeros((4, 1)), H)


@pytest.mark.parametrize('dt', [True, False, np.True_])
def test_boolean_dt_is_refused(dt):
    with pytest.raises(CoreError, match='dt must be a number'):
        step('unicycle', np.zeros(3), [0.5, 0.1], dt)
    with pytest.raises(CoreError, match='dt must be a number'):
        rollout('unicycle', np.zeros(3), np.zeros((3, 2)), dt)
    sim = Simulator('unicycle')
    with pytest.raises(CoreError, match='dt must be a number'):
        sim.step([0.5, 0.1], dt)
    assert sim.ticks == 0


@pytest.mark.parametrize('bad', [['0', '0', '0'], '000', [b'0', 0.0, 0.0], [True, False, True],
                                 [0.0, 0.0, 1j]])
def test_non_numeric_states_are_refused(bad):
    with pytest.raises(CoreError, match='state must be numeric'):
        step('unicycle', bad, [0.5, 0.1], H)
    with pytest.raises(CoreError, match='x0 must be numeric'):
        rollout('unicycle', bad, np.zeros((3, 2)), H)
    with pytest.raises(CoreError, match='x0 must be a sequence of 3 numbers'):
        Simulator('unicycle', x0=bad)


@pytest.mark.parametrize('bad', [['0.5', '0.1'], ['0.5', 0.1], [True, False]])
def test_non_numeric_inputs_are_refused(bad):
    with pytest.raises(CoreError, match='input must be numeric'):
        step('unicycle', np.zeros(3), bad, H)
    with pytest.raises(CoreError, match='controls must be numeric'):
        rollout('unicycle', np.zeros(3), [bad] * 3, H)
    sim = Simulator('unicycle')
    with pytest.raises(CoreError, match='command must be a sequence of 2 numbers'):
        sim.step(bad, H)
    assert sim.ticks == 0 and np.all(sim.state == 0.0)


def test_numeric_types_other_than_float_are_still_taken():
    ints = step('unicycle', [0, 0, 0], [1, 0], 1)
    np.testing.assert_array_equal(ints, [1.0, 0.0, 0.0])
    float32 = step('unicycle', np.zeros(3, dtype=np.float32), np.array([1, 0], np.int64),
                   np.float64(1.0))
    np.testing.assert_array_equal(float32, [1.0, 0.0, 0.0])
    sim = Simulator('unicycle', x0=np.zeros(3, dtype=np.float32))
    sim.step(np.array([1, 0]), 1)
    np.testing.assert_array_equal(sim.state, [1.0, 0.0, 0.0])


@pytest.mark.parametrize('value', ['0.3', True])
def test_non_numeric_parameters_are_refused(value):
    with pytest.raises(CoreError, match="parameter 'wheelbase' must be a number"):
        step('bicycle', np.zeros(3), [0.5, 0.1], H, {'wheelbase': value})
    with pytest.raises(CoreError, match="parameter 'wheelbase' must be a number"):
        Simulator('bicycle', params={'wheelbase': value})
