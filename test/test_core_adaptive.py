"""
The adaptive reference (scipy.integrate.solve_ivp behind step / rollout) against closed forms.

scipy is an optional runtime dependency of the core: these tests skip, naming it, where it is
absent, except the one that checks the error a user gets without it (which fakes its absence).
"""

import math
import sys

from closed_forms import arc
import numpy as np
import pytest
from robodyn_ros.core import (
    ADAPTIVE_METHODS, CoreError, integrator_names, MissingDependency, Model, resolve_method,
    rollout, Simulator, step)
from robodyn_ros.core.adaptive import DEFAULT_RTOL

scipy_integrate = pytest.importorskip('scipy.integrate', reason='scipy is not installed')

IVP = Model.ode(lambda t, x, u, p: x * np.sin(t) ** 2)
X_TRUE_10 = math.exp((10.0 - math.sin(10.0) * math.cos(10.0)) / 2)


@pytest.mark.parametrize('method', sorted(ADAPTIVE_METHODS))
def test_chapter_ivp_to_the_tolerance(method):
    states = rollout(IVP, [1.0], np.zeros((20, 0)), 0.5, method=method)
    # One solve over the horizon (no inputs) at rtol = 1e-10 (LSODA gives about 1e-9).
    assert abs(states[-1, 0] - X_TRUE_10) / X_TRUE_10 < 100 * DEFAULT_RTOL
    loose = rollout(IVP, [1.0], np.zeros((20, 0)), 0.5, method=method, rtol=1e-4, atol=1e-6)
    assert 1e-9 < abs(loose[-1, 0] - X_TRUE_10) / X_TRUE_10 < 1e-2


@pytest.mark.parametrize('method', sorted(ADAPTIVE_METHODS))
def test_unicycle_arc_against_its_closed_form(method):
    x0, v, w, dt, n = (0.4, -1.3, 2.9), 0.5, 0.8, 0.5, 20
    states = rollout('unicycle', x0, np.tile([v, w], (n, 1)), dt, method=method)
    truth = arc(x0, v, w, n * dt)
    assert math.hypot(states[-1, 0] - truth[0], states[-1, 1] - truth[1]) < 1e-7
    assert states[-1, 2] == pytest.approx(truth[2], abs=1e-8)


def test_batch_is_each_trajectory_bit_for_bit():
    rng = np.random.default_rng(4)
    x = rng.normal(size=(5, 4))
    u = rng.uniform(-1, 1, size=(5, 2))
    batch = step('unicycle_dynamic', x, u, 0.3, method='rk45')
    for b in range(5):
        np.testing.assert_array_equal(batch[b], step('unicycle_dynamic', x[b], u[b], 0.3,
                                                     method='rk45'))


def test_simulator_runs_an_adaptive_method():
    sim = Simulator('unicycle', method='dop853', x0=(0.4, -1.3, 2.9))
    for _ in range(10):
        sim.step([0.5, 0.8], 0.1)
    truth = arc((0.4, -1.3, 2.9), 0.5, 0.8, 1.0)
    np.testing.assert_allclose(sim.state, truth, rtol=0, atol=1e-9)


def test_node_choices_are_the_fixed_step_methods_only():
    # The node's integrator parameter offers integrator_names: no per-tick scipy there.
    for name in ('unicycle', 'diff_drive', 'bicycle', 'unicycle_dynamic'):
        assert not set(integrator_names(name)) & set(ADAPTIVE_METHODS)


@pytest.mark.parametrize('kwargs, pattern', [
    ({'method': 'rk4', 'rtol': 1e-6}, 'rtol / atol apply to the adaptive methods'),
    ({'method': None, 'atol': 1e-6}, 'rtol / atol apply to the adaptive methods'),
    ({'method': 'rk45', 'rtol': 0.0}, 'rtol must be finite and > 0'),
    ({'method': 'rk45', 'atol': math.nan}, 'atol must be finite and > 0'),
    ({'method': 'lsoda', 'rtol': 'tight'}, 'rtol must be a number'),
    ({'method': 'rk23'}, "unknown integrator 'rk23'.*rk45, dop853, lsoda"),
])
def test_bad_adaptive_options_are_refused(kwargs, pattern):
    with pytest.raises(CoreError, match=pattern):
        step('unicycle', np.zeros(3), [0.5, 0.1], 0.1, **kwargs)
    with pytest.raises(CoreError, match=pattern):
        rollout('unicycle', np.zeros(3), np.zeros((2, 2)), 0.1, **kwargs)


def test_missing_scipy_is_named(monkeypatch):
    # A None entry in sys.modules makes the import raise ImportError, as if not installed.
    monkeypatch.setitem(sys.modules, 'scipy', None)
    monkeypatch.setitem(sys.modules, 'scipy.integrate', None)
    for call in (lambda: resolve_method('unicycle', 'rk45'),
                 lambda: step('unicycle', np.zeros(3), [0.5, 0.1], 0.1, method='lsoda'),
                 lambda: rollout('unicycle', np.zeros(3), np.zeros((2, 2)), 0.1,
                                 method='dop853'),
                 lambda: Simulator('unicycle', method='rk45')):
        with pytest.raises(MissingDependency, match="'(rk45|lsoda|dop853)' needs scipy") as info:
            call()
        assert isinstance(info.value, ImportError) and isinstance(info.value, ValueError)
    # The fixed-step methods do not need it.
    assert step('unicycle', np.zeros(3), [1.0, 0.0], 1.0, method='rk4')[0] == 1.0
