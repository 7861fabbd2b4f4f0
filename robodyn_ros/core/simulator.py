"""
The per-tick stepper the node's timer and the offline replay both call, and the command hold.

``Simulator.step`` runs: limits (rate relative to the previously applied input, then bounds)
-> integrate with the chosen method -> add process noise (one draw per step) -> wrap heading.
It is deterministic: the same seed and the same (command, dt) sequence give bit-identical
states. For a single robot the exact discretisations run on plain floats (no array
allocation), the other methods through the generic numpy integrators.
"""

import math

import numpy as np

from .errors import CoreError
from .integrators import _advance, check_dt, resolve_method, wrap_angle
from .limits import apply_limits_scalar, validate_limits
from .models import get_model, resolve_params
from .noise import validate_noise_std

__all__ = ['Simulator', 'StepResult', 'CommandHold', 'NS_PER_S', 'tick_period_ns', 'hold_expiry',
           'noise_increment']

NS_PER_S = 1_000_000_000

NOISE_BLOCK = 64
"""Steps of noise a Simulator draws from its generator at once (``Simulator.noise_draw``)."""

# Values float() would take but that are not numbers here (the string '0.5', True).
_NOT_NUMBERS = (str, bytes, bool, np.bool_)


def _float_list(values, n, what, model, names) -> list:
    """
    Return values as a list of n floats (``names`` label them in the message, for ``model``).

    :raises CoreError: not a sequence of n numbers (a string, booleans, the wrong length).
    """
    out = None
    if type(values) is tuple or type(values) is list:  # the per-tick case: floats already
        out = list(values)
        for v in out:
            if type(v) is not float:
                out = None
                break
    try:
        if out is not None:
            pass
        elif isinstance(values, np.ndarray):  # one dtype check, not one per element
            if values.dtype.kind not in 'iuf' or values.ndim != 1:
                raise TypeError
            out = values.astype(float, copy=False).tolist()
        else:
            if isinstance(values, _NOT_NUMBERS):
                raise TypeError
            out = []
            for v in values:
                if type(v) is not float:
                    if isinstance(v, _NOT_NUMBERS):
                        raise TypeError
                    v = float(v)
                out.append(v)
    except (TypeError, ValueError):
        raise CoreError(f'{what} must be a sequence of {n} numbers, got {values!r}') from None
    if len(out) != n:
        raise CoreError(f'{what} must have {n} entries for model {model.name!r} '
                        f'({", ".join(names)}), got {len(out)}')
    return out


def tick_period_ns(publish_rate: float) -> int:
    """
    Return the tick period dt [ns] for a tick rate [Hz], rounded to a whole ns.

    The node's drivers (wall clock and simulated time) and the offline replay all stamp
    ticks on this grid.

    :raises ValueError: the rate is not a finite positive number.
    """
    rate = float(publish_rate)
    if not (math.isfinite(rate) and rate > 0.0):
        raise ValueError(f'publish_rate must be a finite positive rate [Hz], got {publish_rate}')
    return max(1, round(NS_PER_S / rate))


def hold_expiry(age, timeout, expired_after):
    """
    Apply the hold's timeout rule to a held command of ``age`` [s] (``CommandHold.current``).

    :param timeout: [s] (<= 0: disabled).
    :param expired_after: the age fixed by the first tick past the timeout, NaN while none.
    :returns: (expired_after, timed_out): a timeout is fixed by the first age beyond it and
        then final (a later change of ``timeout`` does not restart the robot). Floats for one
        command, arrays (elementwise) for a batch (``core.fleet``).
    """
    fix = (expired_after != expired_after) & (timeout > 0.0) & (age > timeout)
    if isinstance(fix, np.ndarray):
        expired_after = np.where(fix, timeout, expired_after)
    elif fix:
        expired_after = timeout
    return expired_after, (expired_after == expired_after) & (age > expired_after)


def noise_increment(x, std, scale, draw):
    """Return a state component (or array) plus its noise: ``x + std * sqrt(dt) * draw``."""
    return x + std * scale * draw


class StepResult:
    """
    Outcome of one Simulator.step: ``state``, ``u_applied`` (arrays) and ``clipped``.

    Unpacks and indexes like the tuple ``(state, u_applied, clipped)``. The two arrays are
    built when first read: building them costs a third of a step, and the per-tick callers
    (the tick engine, hence the node and the replay) read the plain floats
    (``state_list``, ``u_applied_list``) instead.
    """

    __slots__ = ('_x', '_u', 'clipped', '_state', '_u_applied')

    def __init__(self, state, u_applied, clipped: bool) -> None:
        """Keep the state and input (sequences of floats, not changed afterwards)."""
        self._x = state
        self._u = u_applied
        self.clipped = clipped  # whether the limits changed the command
        self._state = None
        self._u_applied = None

    @property
    def state(self) -> np.ndarray:
        """State after the step, heading in (-pi, pi]."""
        if self._state is None:
            self._state = np.array(self._x, dtype=float)
        return self._state

    @property
    def u_applied(self) -> np.ndarray:
        """Input actually applied over the step (after limits)."""
        if self._u_applied is None:
            self._u_applied = np.array(self._u, dtype=float)
        return self._u_applied

    @property
    def state_list(self) -> list:
        """Return the state as a new list of floats (no array built)."""
        return [float(v) for v in self._x] if isinstance(self._x, np.ndarray) else list(self._x)

    @property
    def u_applied_list(self) -> list:
        """Return the applied input as a new list of floats (no array built)."""
        return [float(v) for v in self._u] if isinstance(self._u, np.ndarray) else list(self._u)

    def __iter__(self):
        """Yield state, u_applied and clipped, as the tuple did."""
        return iter((self.state, self.u_applied, self.clipped))

    def __len__(self) -> int:
        """Return 3, the tuple's length."""
        return 3

    def __getitem__(self, index):
        """Return ``(state, u_applied, clipped)[index]``."""
        return (self.state, self.u_applied, self.clipped)[index]

    def __repr__(self) -> str:
        """Return the tuple's representation."""
        return (f'StepResult(state={self.state!r}, u_applied={self.u_applied!r}, '
                f'clipped={self.clipped!r})')


class Simulator:
    """
    One simulated robot: model, integrator, limits, seeded noise and its current state.

    :param model_name: registry name of the model.
    :param method: integrator name; None -> the model's default ('exact' where it exists).
    :param params: model parameters; missing ones take the model's defaults.
    :param limits: InputLimits or None (no limits).
    :param noise_std: per-state process-noise std [state unit / sqrt(s)], or None (no noise).
    :param noise_seed: seed of the noise generator.
    :param x0: initial state (zeros if None).

    :raises CoreError: any invalid argument, with the reason.
    """

    def __init__(self, model_name, method=None, params=None, limits=None, noise_std=None,
                 noise_seed=None, x0=None):
        self.model = get_model(model_name)
        self._n = self.model.n_states
        self._m = self.model.n_inputs
        self._domain = [(j, lo, hi) for j, (lo, hi) in enumerate(self.model.input_domain)
                        if lo != -math.inf or hi != math.inf]
        self._params = resolve_params(self.model, params)
        self.set_method(method)
        self.set_limits(limits)
        self.set_noise_std(noise_std)
        self.reseed(noise_seed)
        self.reset(x0)

    # --- live configuration (each validates first, so a refusal leaves everything as is) ---

    def set_method(self, method) -> None:
        """Change the integration method (None -> the model's default)."""
        self.method = resolve_method(self.model, method)
        self._exact_scalar = self.model.exact_scalar \
            if self.method == 'exact' and not self.model.time_varying else None

    def set_params(self, params) -> None:
        """Update some or all model parameters (the others keep their values)."""
        resolved = resolve_params(self.model, {**self._params, **(params or {})})
        self._params = resolved

    def set_limits(self, limits) -> None:
        """Replace the input limits (None -> no limits)."""
        limits = validate_limits(self.model, limits)
        self.limits = limits
        self._limits_on = limits.active

    def set_noise_std(self, std) -> None:
        """Replace the per-state noise std (None -> no noise); the generator stream goes on."""
        std = validate_noise_std(self.model, std)
        self.noise_std = std
        self._noise_on = any(s > 0.0 for s in std)

    def reseed(self, seed) -> None:
        """Restart the noise generator from a seed."""
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer))
                                 or seed < 0):
            raise CoreError(f'noise seed must be a non-negative integer or None, got {seed!r}')
        self.noise_seed = seed
        self._rng = np.random.default_rng(seed)
        self._draws: list = []  # the stream's next draws, last first (noise_draw)

    def noise_draw(self) -> list:
        """
        Return the next step's noise draw: n standard normals from the robot's generator.

        Drawn in blocks of ``NOISE_BLOCK`` steps (one generator call, the same values in the
        same order as one call per step: a normal takes the generator's next numbers, nothing
        is cached between calls), served one step at a time.
        """
        draws = self._draws
        if not draws:
            draws = self._draws = self.noise_block().tolist()
            draws.reverse()
        return draws.pop()

    def noise_block(self) -> np.ndarray:
        """Draw the next ``NOISE_BLOCK`` steps' noise, (NOISE_BLOCK, n), from the generator."""
        return self._rng.standard_normal((NOISE_BLOCK, self._n))

    @property
    def params(self) -> dict:
        """Return a copy of the model parameters in use."""
        return dict(self._params)

    # --- state ---

    def reset(self, x0=None) -> None:
        """
        Set the state (zeros if None), applied input to zero, the tick count and time to 0.

        The noise generator is not restarted (call reseed for that).
        """
        if x0 is None:
            x = [0.0] * self._n
        else:
            x = _float_list(x0, self._n, 'x0', self.model, self.model.state_names)
            if not all(math.isfinite(v) for v in x):
                raise CoreError(f'x0 is not finite: {x}')
            hi = self.model.heading_index
            if hi is not None:
                x[hi] = wrap_angle(x[hi])
        self._x = x
        self._u = [0.0] * self._m
        self.ticks = 0
        self.time = 0.0  # [s] simulated time since reset: the sum of the steps' dt

    def set_u_applied(self, u) -> None:
        """
        Set the input the next step's rate limits start from (as if it had just been applied).

        Used by the offline replay of a recording that starts mid-run, where the node's last
        applied input is known from the bag.

        :raises CoreError: u has the wrong length or is not finite (nothing changes).
        """
        values = _float_list(u, self._m, 'u', self.model, self.model.input_names)
        if not all(math.isfinite(v) for v in values):
            raise CoreError(f'u is not finite: {values}')
        self._u = values

    def set_state(self, x) -> None:
        """
        Put the state back to x, keeping the applied input, tick count, time and noise stream.

        For a step the world refused (a collision): the robot stays where it was while its
        command and rate limits go on.

        :raises CoreError: x has the wrong length or is not finite (nothing changes).
        """
        values = _float_list(x, self._n, 'x', self.model, self.model.state_names)
        if not all(math.isfinite(v) for v in values):
            raise CoreError(f'x is not finite: {values}')
        self._x = values

    @property
    def state(self) -> np.ndarray:
        """Return a copy of the current state vector."""
        return np.array(self._x)

    @property
    def state_list(self) -> list:
        """Return a copy of the current state as a list of floats (no array built)."""
        return list(self._x)

    @property
    def u_applied(self) -> np.ndarray:
        """Return the input applied over the last step (a copy); zeros before the first."""
        return np.array(self._u)

    @property
    def u_applied_list(self) -> list:
        """Return a copy of the last applied input as a list of floats (no array built)."""
        return list(self._u)

    def step(self, u_cmd, dt) -> StepResult:
        """
        Advance one tick of dt [s] under the command u_cmd (shape (m,)).

        :raises CoreError: wrong length or non-finite command, dt <= 0, a command outside the
            model's domain, or a non-finite result; the state is then left unchanged.
        """
        u, clipped, dt = self.prepare_step(u_cmd, dt)
        return self.finish_step(self.integrate(u, dt), u, clipped, dt)

    # A step in three parts, so that a batch of robots (core.fleet) can integrate many
    # robots' prepared inputs in one call and still give each robot exactly this step, and
    # a run of steps under one command (TickEngine.run) can prepare it once:
    # prepare_step (command checks, limits, domain) -> integrate -> finish_step (finiteness,
    # noise, heading wrap, commit).

    def prepare_step(self, u_cmd, dt) -> tuple:
        """
        Check a command and dt and apply the limits: the part of ``step`` before integrating.

        :returns: (u, clipped, dt): the input to integrate (a list), whether the limits changed
            the command, and dt as a float.
        :raises CoreError: as ``step`` (nothing changes).
        """
        u = _float_list(u_cmd, self._m, 'command', self.model,
                        self.model.input_names)
        for value in u:
            if not math.isfinite(value):
                raise CoreError(f'command is not finite: {u}')
        if type(dt) is not float or not 0.0 < dt < math.inf:
            dt = check_dt(dt)  # converts another numeric type, or raises with the reason
        if self._limits_on:
            u, clipped = apply_limits_scalar(self.limits, u, self._u, dt)
        else:
            clipped = False
        for j, lo, hi in self._domain:
            if not lo < u[j] < hi:
                raise CoreError(
                    f'input {self.model.input_names[j]!r} = {u[j]} outside the open interval '
                    f'({lo:.6g}, {hi:.6g}) {self.model.input_units[j]}')
        return u, clipped, dt

    def integrate(self, u, dt) -> list:
        """
        Return the state one step of dt [s] under the prepared input u (a list) takes it to.

        The part of ``step`` between ``prepare_step`` and ``finish_step``; nothing changes. A
        non-finite result is left for ``finish_step`` to refuse.
        """
        if self._exact_scalar is not None:
            try:
                return self._exact_scalar(self._x, u, dt, self._params)
            except (ValueError, OverflowError):  # math.sin(inf) for an overflowing omega dt
                return [math.nan]
        with np.errstate(over='ignore', invalid='ignore'):
            return _advance(self.model, self.method, np.array(self._x), np.array(u), dt,
                            self._params, self.time).tolist()

    def finish_step(self, x, u, clipped, dt) -> StepResult:
        """
        Take the integrated state ``x`` (a list) of a prepared step: the part after integrating.

        Checks it is finite, adds the noise draw, wraps the heading and commits state, input,
        tick count and time.

        :raises CoreError: a non-finite result (nothing changes; a noise draw is consumed only
            if the integrated state was finite, as in ``step``).
        """
        # Checked before the noise draw: a refused step must not consume a sample, or the
        # node's noise stream would drift from a replay of its applied inputs.
        self._check_finite(x, dt, u)
        if self._noise_on:
            scale = math.sqrt(dt)
            x = [noise_increment(xi, si, scale, di)
                 for xi, si, di in zip(x, self.noise_std, self.noise_draw())]
            self._check_finite(x, dt, u)
        hi = self.model.heading_index
        if hi is not None:
            theta = x[hi]
            if not -math.pi < theta <= math.pi:
                x[hi] = wrap_angle(theta)
        self._x = x
        self._u = u
        self.ticks += 1
        self.time += dt
        return StepResult(x, u, clipped)

    def step_or_hold(self, u_cmd, dt) -> tuple:
        """
        Advance one tick as the node does with a command the core may refuse.

        Steps under u_cmd; if that is refused (e.g. a command outside the model's domain or
        one that overflows the state), under the last applied input; if that is refused too,
        the state is held. The node's tick and the offline replay both call this, so they
        treat a refused command the same way.

        :returns: (StepResult, the CoreError that refused u_cmd, or None if it was applied).
        """
        try:
            return self.step(u_cmd, dt), None
        except CoreError as exc:
            return self.hold_after_refusal(exc, dt)

    def hold_after_refusal(self, refusal, dt) -> tuple:
        """
        Do what ``step_or_hold`` does once the command was refused: last input, else hold.

        :returns: (StepResult, refusal).
        """
        try:
            return self.step(self._u, dt), refusal
        except CoreError:
            return StepResult(self.state, self.u_applied, False), refusal

    def _check_finite(self, x, dt, u) -> None:
        for value in x:
            if not math.isfinite(value):
                raise CoreError(f'step with {self.method!r} over dt={dt} s produced a '
                                f'non-finite state from {self._x} under input {u}')


class CommandHold:
    """
    Zero-order hold of the last command with a timeout, in the caller's clock.

    A timeout is final: the first ``current(t)`` past it fixes the expiry time, and from then
    on the hold stays at zero (timed out) until a new command arrives, even if ``timeout`` is
    raised or disabled afterwards (a live ``cmd_vel_timeout`` change cannot restart a robot
    that stopped).

    :param timeout: seconds without a command after which the input drops to zero; 0 (or a
        negative value) disables the timeout.
    :param m: input length, for the zero input returned before any command.
    """

    def __init__(self, timeout: float, m: int = 2):
        timeout = float(timeout)
        if not math.isfinite(timeout):
            raise CoreError(f'command timeout must be finite [s], got {timeout}')
        self.timeout = timeout
        self._zero = (0.0,) * m
        self._u = None  # the held command, a tuple of floats
        self._t = None
        self._expired_after = math.nan  # [s] the age past which the held command stays expired

    def accept(self, u, t: float) -> None:
        """
        Take a new command u at time t [s].

        :raises CoreError: u or t is not finite (the held command is then unchanged).
        """
        u = tuple(np.asarray(u, dtype=float).ravel().tolist()) if isinstance(u, np.ndarray) \
            else tuple(map(float, u))
        t = float(t)
        if not (all(map(math.isfinite, u)) and math.isfinite(t)):
            raise CoreError(f'command {list(u)} at t = {t} is not finite; not accepted')
        self.take(u, t)

    def take(self, u: tuple, t: float) -> None:
        """Hold ``u``, a tuple of finite floats, from time t [s] (``accept`` without checks)."""
        self._u = u
        self._t = t
        self._expired_after = math.nan

    def held(self, t: float) -> tuple:
        """
        Return the command to apply at time t [s] as (values, timed_out), values a tuple.

        The rule of ``current`` (which returns arrays); the tick engine reads this. The same
        tuple object while the same command is held (``TickEngine.run`` relies on it).
        """
        u = self._u
        if u is None:
            return self._zero, False
        self._expired_after, timed_out = hold_expiry(t - self._t, self.timeout,
                                                     self._expired_after)
        if timed_out:
            return (self._zero if len(u) == len(self._zero) else (0.0,) * len(u)), True
        return u, False

    def current(self, t: float):
        """
        Return the command to apply at time t [s] as (u, timed_out), u a new array.

        Zero before any command (timed_out False) and once more than ``timeout`` seconds have
        passed since the last one (timed_out True); otherwise the last command. The first call
        past the timeout fixes that timeout for the held command: the hold stays timed out
        past it until the next ``accept``, whatever ``timeout`` is set to later.
        """
        values, timed_out = self.held(float(t))
        return np.array(values, dtype=float), timed_out

    def shift(self, dt: float) -> None:
        """
        Move the held command's time by dt [s], keeping its age (for a clock that jumped).

        :raises CoreError: dt is not finite.
        """
        dt = float(dt)
        if not math.isfinite(dt):
            raise CoreError(f'clock shift must be finite [s], got {dt}')
        if self._t is not None:
            self._t += dt

    def clear(self) -> None:
        """Forget the held command (as before the first one)."""
        self._u = None
        self._t = None
        self._expired_after = math.nan
