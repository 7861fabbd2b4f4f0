"""
Every bad input to the core's public entry points raises a ValueError naming the problem.

Entry points: step, rollout, Simulator (construction, step, live changes), the validators and
the command mapping. NaN never propagates silently: a non-finite value in, or produced, is an
error, not a NaN state.
"""

import math

import numpy as np
import pytest
from robodyn_ros.core import (
    CoreError, get_model, InputLimits, Model, ProcessNoise, resolve_method, rollout, Simulator,
    step, twist_to_input, validate_limits, validate_noise_std, validate_params,
    wheel_speeds_to_input)

NAN, INF = float('nan'), float('inf')
# A user model without a closed form (every registered model has one).
NO_EXACT = Model.ode(lambda x, u, p: -x, time_varying=False, name='decay')
X3, U2 = np.zeros(3), np.array([0.5, 0.1])

STEP_CASES = [
    # (model, x, u, dt, p, method, message pattern)
    ('tricycle', X3, U2, 0.1, None, None, "unknown model 'tricycle'.*unicycle"),
    ('unicycle', X3, U2, 0.1, None, 'verlet', "unknown integrator 'verlet'.*rk4"),
    (NO_EXACT, np.zeros(1), np.zeros(0), 0.1, None, 'exact', 'no exact discretisation'),
    ('unicycle', np.zeros(2), U2, 0.1, None, None, r'state must have shape \(3,\)'),
    ('unicycle', np.zeros((5, 4)), U2, 0.1, None, None, r'state must have shape'),
    ('unicycle', np.zeros((2, 5, 3)), U2, 0.1, None, None, r'state must have shape'),
    ('unicycle', np.array([0.0, NAN, 0.0]), U2, 0.1, None, None, 'state is not finite'),
    ('unicycle', np.array([0.0, 0.0, INF]), U2, 0.1, None, None, 'state is not finite'),
    ('unicycle', X3, np.array([NAN, 0.0]), 0.1, None, None, 'input is not finite'),
    ('unicycle', X3, np.array([0.0, -INF]), 0.1, None, None, 'input is not finite'),
    ('unicycle', X3, np.zeros(3), 0.1, None, None, r'input must have shape \(2,\)'),
    ('unicycle', np.zeros((4, 3)), np.zeros((3, 2)), 0.1, None, None, 'input must have shape'),
    ('unicycle', X3, 'fast', 0.1, None, None, 'input must be numeric'),
    ('unicycle', X3, U2, 0.0, None, None, 'dt must be finite and > 0'),
    ('unicycle', X3, U2, -0.01, None, None, 'dt must be finite and > 0'),
    ('unicycle', X3, U2, NAN, None, None, 'dt must be finite and > 0'),
    ('unicycle', X3, U2, INF, None, None, 'dt must be finite and > 0'),
    ('unicycle', X3, U2, 'soon', None, None, 'dt must be a number'),
    ('diff_drive', X3, U2, 0.1, {'wheel_radius': -0.1}, None, "'wheel_radius' must be positive"),
    ('diff_drive', X3, U2, 0.1, {'wheel_separation': 0.0}, None, "'wheel_separation' must be"),
    ('diff_drive', X3, U2, 0.1, {'wheel_radius': NAN}, None, "'wheel_radius' must be finite"),
    ('diff_drive', X3, U2, 0.1, {'radius': 0.1}, None, "unknown parameter 'radius'"),
    ('bicycle', X3, U2, 0.1, {'wheelbase': 'long'}, None, "'wheelbase' must be a number"),
    ('bicycle', X3, np.array([1.0, math.pi / 2]), 0.1, None, None, "input 'phi' must lie"),
    ('double_integrator', np.array([0, 0, 1e308, 0]), np.array([1e308, 0]), 10.0, None,
     'rk4', 'produced a non-finite state'),
    ('unicycle', X3, np.array([1.0, 1e308]), 1e10, None, 'exact', 'produced a non-finite'),
]


@pytest.mark.parametrize('model, x, u, dt, p, method, pattern', STEP_CASES)
def test_step_rejects(model, x, u, dt, p, method, pattern):
    with pytest.raises(ValueError, match=pattern) as info:
        step(model, x, u, dt, p, method)
    assert isinstance(info.value, CoreError)


ROLLOUT_CASES = [
    ({'controls': np.zeros((10, 3))}, r'controls must have shape \(T, 2\)'),
    ({'controls': np.zeros(10)}, 'controls must have shape'),
    ({'x0': np.zeros((4, 3)), 'controls': np.zeros((5, 10, 2))}, r'or \(4, T, 2\)'),
    ({'controls': np.full((10, 2), NAN)}, 'controls is not finite'),
    ({'x0': np.array([NAN, 0, 0])}, 'x0 is not finite'),
    ({'x0': np.zeros(4)}, r'x0 must have shape \(3,\)'),
    ({'dt': 0.0}, 'dt must be finite and > 0'),
    ({'method': 'exakt'}, "unknown integrator 'exakt'"),
    ({'noise': ProcessNoise((0.1, 0.1), seed=1)}, 'noise std must have 3 entries'),
    ({'noise': ProcessNoise((0.1, -0.1, 0.0), seed=1)}, "noise std of 'y' must be"),
    ({'noise': (0.1, 0.1, 0.1)}, 'noise must be a ProcessNoise'),
    ({'limits': InputLimits((0.0,), (1.0,), (NAN,))}, 'limits.lower must have 2 entries'),
    ({'limits': (1.0, 1.0)}, 'limits must be an InputLimits'),
    ({'controls': np.tile([1.0, 1e308], (3, 1)), 'dt': 1e10, 'method': 'euler'},
     'non-finite state at step 1'),
]


@pytest.mark.parametrize('overrides, pattern', ROLLOUT_CASES)
def test_rollout_rejects(overrides, pattern):
    args = {'model': 'unicycle', 'x0': np.zeros(3), 'controls': np.zeros((10, 2)), 'dt': 0.1}
    args.update(overrides)
    with pytest.raises(ValueError, match=pattern):
        rollout(**args)


LIMIT_CASES = [
    (InputLimits((1.0, NAN), (0.5, NAN), (NAN, NAN)),
     r"lower bound of input 'v' \(1.0 m/s\) is above its upper bound \(0.5 m/s\)"),
    (InputLimits((NAN, NAN), (NAN, NAN), (NAN, -1.0)), "rate limit of input 'omega' must be"),
    (InputLimits((INF, NAN), (NAN, NAN), (NAN, NAN)), 'infinite on the wrong side'),
    (InputLimits((NAN, NAN), (NAN, NAN), (NAN,)), 'limits.rate must have 2 entries'),
    (InputLimits(('a', 0), (1, 1), (1, 1)), 'limits.lower must be a sequence of numbers'),
]


@pytest.mark.parametrize('limits, pattern', LIMIT_CASES)
def test_validate_limits_rejects(limits, pattern):
    with pytest.raises(ValueError, match=pattern):
        validate_limits('unicycle', limits)


def test_bicycle_steering_bound_must_stay_below_right_angle():
    with pytest.raises(ValueError, match="bounds of input 'phi' must lie inside"):
        validate_limits('bicycle', InputLimits((NAN, -2.0), (NAN, 2.0), (NAN, NAN)))
    validate_limits('bicycle', InputLimits((NAN, -0.5), (NAN, 0.5), (NAN, 1.0)))


def test_validators_for_live_parameters():
    with pytest.raises(ValueError, match="'wheelbase' must be positive"):
        validate_params('bicycle', {'wheelbase': -1.0})
    with pytest.raises(ValueError, match='noise std must have 4 entries'):
        validate_noise_std('double_integrator', (0.1,))
    with pytest.raises(ValueError, match="noise std of 'theta' must be finite"):
        validate_noise_std('unicycle', (0.1, 0.1, NAN))
    with pytest.raises(ValueError, match='no exact discretisation'):
        resolve_method(NO_EXACT, 'exact')
    with pytest.raises(ValueError, match="unknown model 'car'"):
        get_model('car')


SIMULATOR_CASES = [
    ({'model_name': 'rover'}, "unknown model 'rover'"),
    ({'method': 'leapfrog'}, "unknown integrator 'leapfrog'"),
    ({'params': {'wheel_radius': 0.0}}, "unknown parameter 'wheel_radius' for model"),
    ({'x0': (0.0, 0.0)}, 'x0 must have 3 entries'),
    ({'x0': (0.0, NAN, 0.0)}, 'x0 is not finite'),
    ({'x0': 'origin'}, 'x0 must be a sequence'),
    ({'noise_std': (1.0, 1.0)}, 'noise std must have 3 entries'),
    ({'noise_seed': -3}, 'noise seed must be a non-negative integer'),
    ({'noise_seed': 1.5}, 'noise seed must be a non-negative integer'),
    ({'limits': InputLimits((0.0, 0.0), (-1.0, 1.0), (NAN, NAN))}, 'above its upper bound'),
]


@pytest.mark.parametrize('kwargs, pattern', SIMULATOR_CASES)
def test_simulator_construction_rejects(kwargs, pattern):
    args = {'model_name': 'unicycle'}
    args.update(kwargs)
    with pytest.raises(ValueError, match=pattern):
        Simulator(**args)


@pytest.mark.parametrize('u, dt, pattern', [
    ((0.1,), 0.1, 'command must have 2 entries'),
    ((0.1, 0.2, 0.3), 0.1, 'command must have 2 entries'),
    ((NAN, 0.0), 0.1, 'command is not finite'),
    ((0.0, INF), 0.1, 'command is not finite'),
    ('go', 0.1, 'command must be a sequence of 2 numbers'),
    ((0.1, 0.0), 0.0, 'dt must be finite and > 0'),
    ((0.1, 0.0), -1.0, 'dt must be finite and > 0'),
    ((0.1, 0.0), NAN, 'dt must be finite and > 0'),
    ((0.1, 0.0), 'later', 'dt must be a number'),
    ((0.1, 0.0), None, 'dt must be a number'),
])
def test_simulator_step_rejects_and_keeps_state(u, dt, pattern):
    sim = Simulator('unicycle', x0=(1.0, 2.0, 0.3))
    with pytest.raises(ValueError, match=pattern):
        sim.step(u, dt)
    assert sim.state.tolist() == [1.0, 2.0, 0.3] and sim.ticks == 0


def test_simulator_rejects_steering_at_right_angle():
    sim = Simulator('bicycle')
    with pytest.raises(ValueError, match="input 'phi' = .* outside the open interval"):
        sim.step((1.0, math.pi / 2), 0.1)


def test_command_mapping_rejects():
    with pytest.raises(ValueError, match='twist command is not finite'):
        twist_to_input('unicycle', NAN, 0.0, {}, None, None)
    with pytest.raises(ValueError, match="unknown steering_input 'wheel'"):
        twist_to_input('bicycle', 1.0, 0.0, {'wheelbase': 0.3}, None, None,
                       steering_input='wheel')
    with pytest.raises(ValueError, match='needs dt > 0'):
        twist_to_input('unicycle_dynamic', 1.0, 0.0, {}, np.zeros(4), None)
    with pytest.raises(ValueError, match='wheel-speed commands need model diff_drive'):
        wheel_speeds_to_input('unicycle', 1.0, 1.0, {})
    with pytest.raises(ValueError, match='wheel speeds are not finite'):
        wheel_speeds_to_input('diff_drive', 1.0, INF, {})
