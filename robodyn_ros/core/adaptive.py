"""
Adaptive reference integration: scipy.integrate.solve_ivp (or odeint) over each step.

The same step / rollout interface as the fixed-step methods (``method='rk45'``, ``'dop853'``,
``'lsoda'`` or ``'odeint'``, with ``rtol`` / ``atol``): a held input is held over the step and
the solver restarts at every step boundary, where a held input may jump (restarting there is
what an adaptive solver should do at a discontinuity). A system without held inputs (no
inputs, or a control function u(t)) is solved once over the whole horizon and sampled on the
step grid (``solve_horizon``, what the chapter's Problem 1 does with ``odeint``).

scipy is an optional dependency of the core: it is imported on use (when an adaptive method
is chosen), never when ``robodyn_ros.core`` is imported, and its absence is reported by
name (``MissingDependency``). The rest of the core is numpy only (test_layering).

A batch is integrated one trajectory at a time, so each keeps its own step-size control and
the vectorisation contract ``step(x)[b] == step(x[b])`` holds bit for bit (solving the
flattened batch as one system would couple the step sizes through the error norm). This is a
reference, not a fast path.
"""

import math

import numpy as np

from .errors import check_number, CoreError, MissingDependency

__all__ = ['ADAPTIVE_METHODS', 'DEFAULT_RTOL', 'DEFAULT_ATOL', 'adaptive_step',
           'check_tolerances', 'solve_horizon', 'solve_ivp_function']

ADAPTIVE_METHODS = {'rk45': 'RK45', 'dop853': 'DOP853', 'lsoda': 'LSODA', 'odeint': None}
"""Adaptive method names -> scipy.integrate.solve_ivp method names (odeint: its own call)."""

DEFAULT_RTOL = 1e-10
"""Default relative tolerance: tight, since these are references (scipy's own is 1e-3)."""
DEFAULT_ATOL = 1e-12
"""Default absolute tolerance [state units] (scipy's own is 1e-6)."""


def solve_ivp_function(method='an adaptive method'):
    """
    Return scipy.integrate.solve_ivp, imported now.

    :raises MissingDependency: scipy is not installed (the message names it and the method).
    """
    try:
        from scipy.integrate import solve_ivp
    except ImportError as exc:
        raise MissingDependency(
            f'integrator {method!r} needs scipy (scipy.integrate.solve_ivp), which is not '
            'installed: pip install scipy, or apt install python3-scipy') from exc
    return solve_ivp


def check_tolerances(method, rtol, atol):
    """
    Return (rtol, atol) for an adaptive method, defaults filled in; None for another method.

    :raises CoreError: a tolerance that is not a finite positive number, or one given for a
        fixed-step method (where it would silently do nothing).
    """
    if method not in ADAPTIVE_METHODS:
        if rtol is not None or atol is not None:
            raise CoreError(f'rtol / atol apply to the adaptive methods '
                            f'({", ".join(ADAPTIVE_METHODS)}) only, not to {method!r}')
        return None
    out = []
    for name, value, default in (('rtol', rtol, DEFAULT_RTOL), ('atol', atol, DEFAULT_ATOL)):
        out.append(default if value is None else check_number(value, name, positive=True))
    return tuple(out)


def _solve(method, rhs, times, y0, tolerances):
    """Return the solution at ``times`` (len(times), n) from one solve, or NaN on failure."""
    from scipy import integrate
    rtol, atol = tolerances if tolerances is not None else (DEFAULT_RTOL, DEFAULT_ATOL)
    if method == 'odeint':
        y, info = integrate.odeint(rhs, y0, times, tfirst=True, rtol=rtol, atol=atol,
                                   full_output=True)
        ok = info['message'] == 'Integration successful.'
    else:
        solution = integrate.solve_ivp(rhs, (times[0], times[-1]), y0, t_eval=times,
                                       method=ADAPTIVE_METHODS[method], rtol=rtol, atol=atol)
        ok, y = solution.success, solution.y.T
    return y if ok and y.shape[0] == len(times) else np.full((len(times), len(y0)), math.nan)


def _rows(model, method, x, u, times, p, time_varying, tolerances):
    """Solve each row of x (n,) or (B, n) over ``times``, u held; (..., len(times), n)."""
    solve_ivp_function(method)
    f = model.f

    def solve(x_row, u_row):
        if time_varying:
            def rhs(time, y):
                return np.array(f(time, y, u_row, p), dtype=float)
        else:
            def rhs(_, y):
                return np.array(f(y, u_row, p), dtype=float)  # a copy: f may return y
        return _solve(method, rhs, times, np.array(x_row, dtype=float), tolerances)

    if x.ndim == 1:
        return solve(x, u)
    shared = u.ndim == 1
    return np.stack([solve(x[b], u if shared else u[b]) for b in range(x.shape[0])])


def adaptive_step(model, method, x, u, dt, p, t=None, tolerances=None):
    """
    Integrate one step of dt with u held by solve_ivp or odeint (unchecked); a new array.

    ``method`` is a key of ADAPTIVE_METHODS; x (n,) or (B, n), u (m,) or (B, m).

    ``t`` [s] is the start time for a time-varying model (None: autonomous, the solver's
    clock starts at 0). A solver failure gives a NaN state, which the callers report.
    """
    t0 = 0.0 if t is None else t
    return _rows(model, method, x, u, np.array([t0, t0 + dt]), p, t is not None,
                 tolerances)[..., -1, :]


def solve_horizon(model, method, x, times, p, tolerances=None):
    """
    Solve an input-free model once over ``times`` [s] per row; (..., len(times), n).

    The samples come from the solver's dense output (solve_ivp's t_eval, odeint's grid):
    one solve, no restarts. A failure gives NaN rows, which the caller reports.
    """
    return _rows(model, method, x, np.zeros(0), np.asarray(times, dtype=float), p,
                 model.time_varying, tolerances)
