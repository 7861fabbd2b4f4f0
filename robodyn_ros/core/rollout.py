"""Rollouts: one call for one trajectory or a batch of B trajectories, looping over time only."""

import math

import numpy as np

from . import adaptive
from .errors import CoreError
from .integrators import (
    _advance, _as_float_array, check_dt, check_input, check_state, check_time, resolve_method,
    wrap_heading)
from .limits import apply_limits, validate_limits
from .models import get_model, resolve_params
from .noise import ProcessNoise, validate_noise_std

__all__ = ['rollout']


BLOCK_SIZE = 4096
"""Robots per block of a batched rollout (a few hundred kB per state array)."""


def rollout(model, x0, controls, dt, p=None, method=None, limits=None, noise=None, *,
            t0=0.0, rtol=None, atol=None):
    """
    Simulate T steps of one trajectory or a batch, the input held over each step.

    Per step: limits (rate relative to the previously applied input, starting from rest,
    u = 0; then bounds) -> integrate -> add process noise (one draw of shape (n,) or (B, n))
    -> wrap the heading. The same sequence as Simulator.step.

    :param model: a Model or its registry name.
    :param x0: initial state, (n,) or (B, n).
    :param controls: (T, m), shared by the whole batch, or (B, T, m), one sequence per trajectory.
    :param dt: step size [s], > 0.
    :param p: model parameters (defaults filled in).
    :param method: integrator name; None -> default_integrator(model).
    :param limits: InputLimits or None.
    :param noise: ProcessNoise or None.
    :param t0: time of x0 [s]; step k runs from t0 + k dt (seen by time-varying models only).
    :param rtol: relative tolerance of an adaptive method (rk45, dop853, lsoda).
    :param atol: absolute tolerance of an adaptive method.

    :returns: States of shape (T + 1, n) or (B, T + 1, n); index 0 is x0.

    :raises CoreError: bad shapes, non-finite values, dt <= 0, unknown names, or a non-finite
        state produced on the way (the step index is named).
    """
    model = get_model(model)
    method = resolve_method(model, method)
    tolerances = adaptive.check_tolerances(method, rtol, atol)
    p = resolve_params(model, p)
    x = check_state(model, x0, 'x0').copy()
    dt = check_dt(dt)
    t0 = check_time(t0, 't0')
    batch = x.shape[:-1]
    controls = _as_float_array(controls, 'controls')
    m = model.n_inputs
    if controls.ndim == 2 and controls.shape[1] == m:
        per_trajectory = False
    elif controls.ndim == 3 and batch and controls.shape[0] == batch[0] \
            and controls.shape[2] == m:
        per_trajectory = True
    else:
        want = f'(T, {m})' + (f' or ({batch[0]}, T, {m})' if batch else '')
        raise CoreError(f'controls must have shape {want} for model {model.name!r}, '
                        f'got shape {controls.shape}')
    # Every (trajectory, step) row at once; the row count is explicit, which works for m = 0.
    rows = controls.reshape(math.prod(controls.shape[:-1]), m)
    check_input(model, rows, rows.shape[:-1], 'controls')
    limits = validate_limits(model, limits) if limits is not None else None
    if limits is not None and not limits.active:
        limits = None
    rng = None
    if noise is not None:
        if not isinstance(noise, ProcessNoise):
            raise CoreError(f'noise must be a ProcessNoise, got {type(noise).__name__}')
        validate_noise_std(model, noise.std)
        rng = noise.generator() if noise.active else None

    n_steps = controls.shape[-2]
    # Time-major storage, and for a batch component-major within a step: history[k, i] holds
    # component i of the whole batch at step k, contiguous, which is what the Fortran-ordered
    # blocks below copy into without a transpose.
    history = np.empty((n_steps + 1,) + x.shape[::-1])
    history[0] = x.T
    with np.errstate(over='ignore', invalid='ignore'):  # overflow is reported below
        _run(model, method, p, dt, limits, noise, rng, controls, per_trajectory, x, history,
             t0, tolerances)
    # (T + 1, n) for one trajectory; (T + 1, n, B) -> (B, T + 1, n) as a view for a batch.
    return history.transpose(2, 0, 1) if batch else history


def _run(model, method, p, dt, limits, noise, rng, controls, per_trajectory, x, history, t0,
         tolerances):
    """Fill history[1:] step by step (unchecked inner loop of rollout)."""
    batch = x.shape[:-1]
    m = model.n_inputs
    # Cache-sized blocks of the batch, so a block's step and its RK4 stages stay in the CPU
    # cache, each held in Fortran order so that every component x[..., i] is contiguous.
    blocks = [slice(i, i + BLOCK_SIZE) for i in range(0, batch[0], BLOCK_SIZE)] if batch \
        else [Ellipsis]
    x_blocks = [np.asfortranarray(x[b]) for b in blocks]
    u_prev = [np.zeros(x_block.shape[:-1] + (m,)) for x_block in x_blocks]
    for k in range(history.shape[0] - 1):
        increment = noise.sample(rng, x.shape, dt) if rng is not None else None
        slab = history[k + 1].T  # (..., n) view
        for i, b in enumerate(blocks):
            u = controls[b, k, :] if per_trajectory else controls[k]
            if limits is not None:
                u, _ = apply_limits(limits, u, u_prev[i], dt)
                u_prev[i] = u
            x_next = _advance(model, method, x_blocks[i], u, dt, p, t0 + k * dt, tolerances)
            if increment is not None:
                x_next += increment[b]
            wrap_heading(model, x_next)
            # One cheap reduction per block; the elementwise test only if the sum is not finite.
            if not math.isfinite(x_next.sum()) and not np.isfinite(x_next).all():
                raise CoreError(f'rollout produced a non-finite state at step {k + 1} '
                                f'(t = {t0 + (k + 1) * dt:g} s): input or step too large')
            x_blocks[i] = x_next
            slab[b] = x_next
