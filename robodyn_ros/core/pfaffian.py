"""
Pfaffian (no-slip) constraints A(q, u) q' = 0 along sampled trajectories, and slip detection.

A trajectory is known only at its samples, so its velocity over a step has to be
reconstructed. The checker takes the constant twist (body velocity v_x, v_y and yaw rate
omega held over the step, the SE(2) exponential) that carries one sampled pose into the next:

    omega = wrap(theta_1 - theta_0) / dt,  h = omega dt / 2,  theta_m = theta_0 + h,
    (v_x, v_y) = R(theta_m)^T (p_1 - p_0) / (dt sinc(h)),

and evaluates each constraint with that velocity at the mid-step heading theta_m. A
zero-order-hold arc (what every model's exact step produces) is a constant twist, so an exact
trajectory gives zero residual to rounding, at any step size. Measured against the heading at
the start of the step instead, the same exact arc would show a spurious lateral velocity of
v sin(omega dt / 2), about v omega dt / 2: 2.5e-3 m/s at v = 0.5 m/s, omega = 1 rad/s, dt =
0.01 s, which a user could take for slip. The samples must be dense enough that the heading
turns by less than pi between two of them.

The rear-wheel (no-slip) residual is the lateral velocity -v_y [m/s] (``Model.constraint``
convention x' sin(theta) - y' cos(theta)). The bicycle's front wheel, at distance L ahead
along the heading and steered by phi, must roll along theta + phi:

    x_f' sin(theta + phi) - y_f' cos(theta + phi) = x' sin(theta + phi) - y' cos(theta + phi)
        - L theta' cos(phi) = v_x sin(phi) - v_y cos(phi) - L omega cos(phi) = 0,

which with v_y = 0 is the bicycle's omega = v tan(phi) / L. For the extended unicycle under
an acceleration a the exact chord leaves the mid-step heading by a dt^2 g(h) (models.py), so
its exact trajectory shows a residual of about a omega dt^2 / 12 [m/s], second order in dt.
"""

import math
from typing import NamedTuple

import numpy as np

from .errors import CoreError
from .integrators import _as_float_array, check_dt, check_state, wrap_angle
from .models import get_model, resolve_params, sinc_g

__all__ = ['constant_twist', 'trajectory_residuals', 'detect_slip', 'SlipReport',
           'constraint_names']


def constant_twist(poses, dt):
    """
    Return (v_x, v_y, omega, theta_mid) of the constant twist between consecutive poses.

    :param poses: (..., N, 3) samples (x [m], y [m], theta [rad]); extra state components
        after the first three are ignored.
    :param dt: the sample spacing [s], a float or (..., N - 1) per interval.
    :returns: Arrays of shape (..., N - 1): body-frame velocity [m/s], yaw rate [rad/s] and
        the mid-step heading [rad] (see the module docstring).
    """
    poses = np.asarray(poses, dtype=float)
    d = np.diff(poses[..., :3], axis=-2)
    turn = wrap_angle(d[..., 2])
    h = 0.5 * turn
    theta_mid = poses[..., :-1, 2] + h
    sinc, _ = sinc_g(h)
    c, s = np.cos(theta_mid), np.sin(theta_mid)
    scale = 1.0 / (dt * sinc)
    v_x = (d[..., 0] * c + d[..., 1] * s) * scale
    v_y = (d[..., 1] * c - d[..., 0] * s) * scale
    return v_x, v_y, turn / dt, theta_mid


def constraint_names(model, with_input=True) -> tuple:
    """Return a model's Pfaffian constraint names, in the column order of the residuals."""
    return tuple(c.name for c in get_model(model).constraints
                 if with_input or not c.needs_input)


def trajectory_residuals(model, states, dt, controls=None, p=None):
    """
    Return the Pfaffian residuals of a sampled trajectory, per step, at the mid-step heading.

    :param model: a Model or its registry name (a model with a heading and constraints).
    :param states: (T + 1, n) or (B, T + 1, n), e.g. what ``rollout`` returns.
    :param dt: sample spacing [s].
    :param controls: (T, m) or (B, T, m), the input held over each step; needed by the
        constraints that depend on the input (the bicycle's front wheel), else optional.
    :param p: model parameters.
    :returns: (T, k) or (B, T, k) residuals [m/s], columns in ``constraint_names(model)``
        order (those needing an input are left out when controls is None).
    :raises CoreError: a model without constraints, bad shapes or values.
    """
    model = get_model(model)
    if not model.constraints or model.heading_index != 2:
        raise CoreError(f'model {model.name!r} has no Pfaffian constraint to check')
    p = resolve_params(model, p)
    dt = check_dt(dt)
    states = _as_float_array(states, 'states')
    if states.ndim not in (2, 3) or states.shape[-1] != model.n_states or states.shape[-2] < 2:
        raise CoreError(f'states must have shape (T + 1, {model.n_states}) or '
                        f'(B, T + 1, {model.n_states}) with T >= 1, got {states.shape}')
    check_state(model, states.reshape(-1, model.n_states), 'states')
    if controls is not None:
        controls = _as_float_array(controls, 'controls')
        want = states.shape[:-2] + (states.shape[-2] - 1, model.n_inputs)
        if controls.shape != want:
            raise CoreError(f'controls must have shape {want}, got {controls.shape}')
    v_x, v_y, omega, theta_mid = constant_twist(states, dt)
    c, s = np.cos(theta_mid), np.sin(theta_mid)
    mid = np.array(states[..., :-1, :])
    mid[..., 2] = theta_mid
    x_dot = np.zeros(mid.shape)
    x_dot[..., 0] = v_x * c - v_y * s
    x_dot[..., 1] = v_x * s + v_y * c
    x_dot[..., 2] = omega
    columns = []
    for constraint in model.constraints:
        if constraint.needs_input and controls is None:
            continue
        columns.append(constraint.residual(mid, controls, x_dot, p))
    return np.stack(columns, axis=-1)


class SlipReport(NamedTuple):
    """What ``detect_slip`` found in a recorded trajectory."""

    lateral_speed: np.ndarray
    """Lateral (body v_y) velocity per interval [m/s], shape (N - 1,)."""
    slipping: np.ndarray
    """Whether |lateral_speed| exceeds the threshold, per interval."""
    intervals: list
    """(t_start [s], t_end [s], peak |v_y| [m/s]) of each run of slipping intervals."""
    max_lateral_speed: float
    """The largest |v_y| [m/s] (0 for fewer than two samples)."""


def detect_slip(t, poses, threshold=0.01) -> SlipReport:
    """
    Flag slip in a recorded planar trajectory (e.g. a bag's odometry poses).

    The lateral velocity of the constant twist between consecutive samples (see the module
    docstring), so a vehicle that follows arcs without slipping reads zero at any sampling
    rate, and one pushed sideways reads the push.

    :param t: (N,) sample times [s], strictly increasing (spacing may vary).
    :param poses: (N, 3) x [m], y [m], theta [rad] (yaw, any branch).
    :param threshold: |v_y| [m/s] above which an interval counts as slipping.
    :raises CoreError: bad shapes, non-finite values, times not increasing, threshold <= 0.
    """
    t = _as_float_array(t, 't')
    poses = _as_float_array(poses, 'poses')
    if t.ndim != 1 or poses.shape != (t.size, 3):
        raise CoreError(f'poses must have shape (N, 3) for N = {t.size} times (t of shape '
                        f'{t.shape}), got {poses.shape}')
    if not (np.isfinite(t).all() and np.isfinite(poses).all()):
        raise CoreError('t and poses must be finite')
    threshold = float(threshold)
    if not (math.isfinite(threshold) and threshold > 0.0):
        raise CoreError(f'threshold must be finite and > 0 [m/s], got {threshold}')
    if t.size < 2:
        return SlipReport(np.zeros(0), np.zeros(0, dtype=bool), [], 0.0)
    dt = np.diff(t)
    if not (dt > 0.0).all():
        k = int(np.argmin(dt > 0.0))
        raise CoreError(f'times must increase strictly; t[{k + 1}] = {t[k + 1]} follows '
                        f't[{k}] = {t[k]}')
    _, v_y, _, _ = constant_twist(poses, dt)
    slipping = np.abs(v_y) > threshold
    intervals = []
    k = 0
    while k < slipping.size:
        if slipping[k]:
            end = k
            while end + 1 < slipping.size and slipping[end + 1]:
                end += 1
            intervals.append((float(t[k]), float(t[end + 1]),
                              float(np.max(np.abs(v_y[k:end + 1])))))
            k = end + 1
        else:
            k += 1
    return SlipReport(v_y, slipping, intervals, float(np.max(np.abs(v_y))))
