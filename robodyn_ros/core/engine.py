"""
One robot's tick: the rules the node and the offline replay share, with no ROS in them.

``RobotSpec`` is a robot's configuration (the node builds it from its parameter table, the
replay from the same table through ``cli.common.load_spec``, a test or a notebook by hand).
``TickEngine`` owns the robot's ``Simulator`` and ``CommandHold`` and applies, in one place:

- Commands in: ``offer_twist`` (linear.x [m/s], angular.z [rad/s]), ``offer_input`` (a model
  input, e.g. a recorded applied input) and ``offer_wheel_speeds`` ([left, right] rad/s,
  mapped on arrival for diff_drive), each with ``now_ns``, the stamp of the tick that takes it,
  and optionally the command's own stamp. A command with a non-finite value is refused; so is
  a twist or wheel-speed command with a value beyond ``commands.COMMAND_BOUND`` (1e6 in SI
  units), and a twist whose mapped input is not finite (the inverse kinematics of a huge but
  finite value overflow): not accepted, counted rejected, the held command and its timeout
  run on as if it had not come.
- The stale-stamp rule (``stamp_is_stale``): a stamped command older than
  ``cmd_vel_timeout`` at ``now_ns`` is refused; otherwise it is accepted at ``min(stamp,
  now)``. No stamp (or a zero stamp) means "now".
- The hold and its timeout (``CommandHold``, seconds of the caller's clock): the latest accepted
  command drives every tick until ``cmd_vel_timeout`` has passed since it was accepted (0
  disables); a timed-out hold stays stopped until the next command.
- Timed out, or no command yet, means a zero twist: limited and mapped like any twist (so a
  rate limit brakes and a bicycle keeps its steering angle at v = 0).
- A twist is limited (``twist_limits``) and mapped (``core.commands.limited_twist_to_input``)
  at every tick, because the mapping may depend on the state; an input is held as it is.
- The step: ``Simulator.step_or_hold`` by exactly dt = 1 / publish_rate (input limits, noise;
  a refused command drives the last applied input, else the state is held).
- ``reset`` / ``teleport``: the state set at rest, the hold cleared, the reset epoch counted.
- Counts of what was decided (``EngineCounts``), for the node's diagnostics.

``tick(t_ns)`` returns a ``TickResult``: the state at the END of the step that ``t_ns`` closes,
the input applied over it, the body twist, whether limits clipped, whether the command timed
out, the refusal (if any), whether this tick was the first to apply a new command, and the
reset epoch. The engine is not thread-safe: the node calls it under its lock.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
import math
from typing import NamedTuple

import numpy as np

from .commands import COMMAND_BOUND, limited_twist_to_input, twist_mapping_is_constant, \
    twist_to_input, wheel_speeds_to_input
from .errors import CoreError
from .limits import InputLimits, TwistLimits, validate_limits
from .models import body_velocity, body_velocity_scalar, resolve_params
from .noise import validate_noise_std
from .odometry import validate_encoder_noise, WheelOdometry
from .simulator import CommandHold, Simulator, tick_period_ns
from .world import gate_steps, OccupancyGrid

__all__ = ['RobotSpec', 'TickEngine', 'TickResult', 'EngineCounts', 'Refusal', 'EngineRun',
           'RunError', 'stamp_is_stale', 'step_twists', 'NEVER']

_TWIST = 'twist'
_INPUT = 'input'

NEVER = 2 ** 63 - 1
"""[ns] ``TickEngine.run``'s next receive time once no command is left to offer."""


@dataclass(frozen=True)
class RobotSpec:
    """
    One robot's configuration: what the tick engine needs, plus its frame ids.

    The defaults are the node's parameter defaults (``node.params`` takes them from here).
    ``model`` .. ``x0`` are the ``Simulator`` arguments (``simulator()`` builds it).
    """

    model: str
    method: str | None = None
    """Integrator name; None: the model's default (exact where it exists, else rk4)."""
    params: Mapping[str, float] = field(default_factory=dict)
    """Model parameters (wheel_radius [m], ...); missing ones take the model's defaults."""
    limits: InputLimits | None = None
    noise_std: Sequence[float] | None = None
    """Process-noise std per state [state unit / sqrt(s)]; None: no noise."""
    noise_seed: int | None = None
    x0: Sequence[float] | None = None
    """Initial state, also the target of ``reset()``; None: zeros."""
    cmd_vel_timeout: float = 0.5
    """[s] without a command after which the robot stops; 0 disables."""
    steering_input: str = 'yaw_rate'
    """Bicycle: angular.z as a yaw rate or as the steering angle (``STEERING_INPUTS``)."""
    publish_rate: float = 50.0
    """Tick rate [Hz]: dt = 1 / publish_rate."""
    odom_frame_id: str = 'odom'
    """The odometry frame (prefix applied); for outputs, the engine does not read it."""
    base_frame_id: str = 'base_link'
    """The body frame (prefix applied); for outputs."""
    twist_limits: TwistLimits | None = None
    """Limits on a twist before the mapping (None: none)."""
    footprint_radius: float = 0.0
    """[m] radius of the disc that collides with the map's occupied cells; 0: no collisions."""
    encoder_std: Sequence[float] | None = None
    """Odometry measurement noise per input [input unit * sqrt(s)] (core.odometry); None: 0."""
    encoder_scale: Sequence[float] | None = None
    """Odometry scale error per input (a fraction); None: 0."""
    encoder_seed: int | None = None
    """Seed of the odometry measurement noise."""
    encoder_motion_std: Sequence[float] | None = None
    """Odometry noise per unit of motion [sqrt(input unit * s)] (core.odometry); None: 0."""
    encoder_count: Sequence[float] | None = None
    """Odometry quantisation step per input [input unit * s]; None: none."""

    @property
    def dt(self) -> float:
        """Return the step [s], 1 / publish_rate."""
        return 1.0 / float(self.publish_rate)

    @property
    def noisy(self) -> bool:
        """Whether process noise is on."""
        return self.noise_std is not None and any(float(s) > 0.0 for s in self.noise_std)

    def encoder_noise(self):
        """
        Return the odometry's EncoderNoise (``core.odometry``).

        :raises CoreError: invalid encoder errors for the model.
        """
        return validate_encoder_noise(self.model, self.encoder_std, self.encoder_scale,
                                      self.encoder_seed, motion_std=self.encoder_motion_std,
                                      count=self.encoder_count)

    def simulator(self, x0: Sequence[float] | None = None) -> Simulator:
        """
        Return a fresh Simulator for this robot (at ``x0``, else ``self.x0``).

        :raises CoreError: an invalid model, method, parameter, limit, noise or state.
        """
        return Simulator(self.model, self.method, dict(self.params), self.limits,
                         self.noise_std, self.noise_seed, self.x0 if x0 is None else x0)


@dataclass
class EngineCounts:
    """What the engine decided so far (the node's diagnostics report them)."""

    accepted: int = 0
    rejected: int = 0  # stale or non-finite commands (the node adds what it rejects itself)
    stale: int = 0
    clipped: int = 0  # commands the limits changed on the first tick applying them
    limited_ticks: int = 0  # ticks whose command the limits changed
    timeouts: int = 0  # times the hold timed out
    steps: int = 0
    collisions: int = 0  # steps not taken because the footprint would have hit the map


class Refusal(NamedTuple):
    """Why a command was not accepted."""

    kind: str
    """'non_finite', 'out_of_range' or 'stale'."""
    text: str
    """One line for a log, without the topic name."""


class TickResult(NamedTuple):
    """What one tick produced."""

    state: list[float]
    """State at the end of the step, heading in (-pi, pi]."""
    u_applied: list[float]
    """Model input applied over the step (after limits and timeout)."""
    twist: tuple[float, float, float]
    """Body twist (v_x [m/s], v_y [m/s], omega_z [rad/s]) at the end of the step."""
    clipped: bool
    """Whether the twist limits or the input limits changed the command."""
    timed_out: bool
    """Whether the held command had timed out (a zero twist was applied)."""
    refusal: CoreError | None
    """Why the core refused the command (the last input, or the state, was held), or None."""
    fresh: bool
    """Whether this was the first tick to apply a newly accepted command."""
    epoch: int
    """Resets and teleports so far."""
    odom: list[float] | None = None
    """The wheel odometry's state in the odom frame (``state`` is the truth, map frame)."""
    odom_twist: tuple[float, float, float] | None = None
    """Body twist the odometry reports (from the measured input)."""
    blocked: bool = False
    """Whether the step was not taken because the footprint would have hit the map."""
    map_to_odom: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """The map -> odom transform (x [m], y [m], yaw [rad]) at the end of the step."""


class EngineRun(NamedTuple):
    """What ``TickEngine.run`` kept of each step: one row per step, in order."""

    odom: np.ndarray
    """(k, n) the odometry's state after each step (``TickResult.odom``)."""
    state: np.ndarray
    """(k, n) the true state after each step (``TickResult.state``)."""
    u_applied: np.ndarray
    """(k, m) the input applied over each step."""
    odom_twist: np.ndarray
    """(k, 3) the body twist the odometry reports after each step."""
    timed_out: np.ndarray
    """(k,) bool: whether the held command had timed out at that step."""


class RunError(CoreError):
    """A step of ``TickEngine.run`` failed; ``t_ns`` is its time [ns]."""

    def __init__(self, message: str, t_ns: int) -> None:
        """Keep the core's message and the time of the step."""
        super().__init__(message)
        self.t_ns = t_ns


def step_twists(model, x, u, odom, u_measured, blocked, p) -> tuple:
    """
    Return (true body twist, the odometry's) after committed steps: zero where one was blocked.

    The odometry's twist is the truth's where the measured input is the applied one, else the
    model's body velocity of the odometry's state under the measured input. One step: ``x``,
    ``u``, ``odom``, ``u_measured`` sequences of floats and ``blocked`` a bool, giving two
    3-tuples (``models.body_velocity_scalar``); k steps (``TickEngine.run``): (k, n) / (k, m)
    arrays and a (k,) bool array, giving two (k, 3) arrays, row i bit for bit step i's.
    """
    if not isinstance(blocked, np.ndarray):
        if blocked:
            return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
        twist = body_velocity_scalar(model, x, u, p)
        return twist, twist if u_measured == u else \
            body_velocity_scalar(model, odom, u_measured, p)

    def rows(states, inputs):
        if model.name == 'bicycle':  # np.tan one step at a time, as for one step
            return np.array([body_velocity_scalar(model, xi, ui, p) for xi, ui in
                             zip(states.tolist(), inputs.tolist())], dtype=float).reshape(-1, 3)
        return np.column_stack(body_velocity(model, states, inputs, p)).reshape(-1, 3)

    twist = rows(x, u)
    same = (u_measured == u).all(axis=1)
    odom_twist = twist if same.all() else np.where(same[:, None], twist,
                                                   rows(odom, u_measured))
    if blocked.any():
        moved = ~blocked[:, None]
        return np.where(moved, twist, 0.0), np.where(moved, odom_twist, 0.0)
    return twist, odom_twist


def step_counts(clipped, fresh) -> tuple:
    """
    Return what a step taken adds to the counts: (limited ticks, clipped commands).

    A clipped step counts as a limited tick, and as a clipped command once per command (while
    its command is fresh). One robot's bools (``TickEngine.count_step``) or, elementwise, a
    fleet's arrays of the robots that stepped (``core.fleet``'s array path).
    """
    return clipped, clipped & fresh


def stamp_is_stale(stamp_ns: int, now_ns: int, timeout: float) -> bool:
    """
    Whether a command stamped ``stamp_ns`` is too old to accept at ``now_ns`` (both [ns]).

    Older than ``timeout`` [s] (> 0; 0 disables the rule); a zero stamp is never stale.
    """
    return stamp_ns != 0 and timeout > 0.0 and (now_ns - stamp_ns) * 1e-9 > timeout


class TickEngine:
    """
    One simulated robot ticking under commands (see the module docstring for the rules).

    :param spec: the robot's configuration.
    :param x0: start state (default ``spec.x0``); ``reset()`` still returns to ``spec.x0``.
    :raises CoreError: the spec does not build a Simulator, or the rate or timeout is invalid.
    """

    def __init__(self, spec: RobotSpec, *, x0: Sequence[float] | None = None) -> None:
        try:
            tick_period_ns(spec.publish_rate)
        except ValueError as exc:
            raise CoreError(str(exc)) from None
        self._sim = spec.simulator(x0)
        self._model = self._sim.model
        self._odometry = WheelOdometry(spec.model, self._sim.method, self._sim.params,
                                       spec.encoder_noise())
        self._odometry.start(self._sim.state.tolist())
        self._grid: OccupancyGrid | None = None
        self._hold = CommandHold(spec.cmd_vel_timeout, m=2)
        self._dt = spec.dt
        self._step_dt = spec.dt  # the step the odometry integrates over (``decide`` sets it)
        self._kind: str | None = None  # of the held command; None: nothing held
        self._fresh = False
        self._timed_out = False
        self._held = ((0.0, 0.0), False)  # what the hold gave the last decide
        self.epoch = 0
        self._counts = EngineCounts()
        self._use(spec)

    def _use(self, spec: RobotSpec) -> None:
        self.spec = spec
        self._params = self._sim.params
        # All NaN (the node's default parameters) limits nothing: no call at every tick.
        limits = spec.twist_limits
        self._twist_limits = limits if limits is not None and limits.active else None
        self._steering = spec.steering_input
        self._hold.timeout = float(spec.cmd_vel_timeout)
        radius = float(spec.footprint_radius)
        if not (math.isfinite(radius) and radius >= 0.0):
            raise CoreError(f'footprint radius must be finite and >= 0 [m], got {radius}')
        self._radius = radius

    # --- configuration ---------------------------------------------------------------------

    def reconfigure(self, spec: RobotSpec) -> None:
        """
        Take a live change of parameters, limits, noise std, timeout, steering input or frames.

        The model, method, rate and noise seed are fixed at construction. Everything is
        checked before anything changes.

        :raises CoreError: a fixed field changed or a value is invalid (nothing changed).
        """
        old = self.spec
        for name in ('model', 'method', 'publish_rate', 'noise_seed', 'encoder_std',
                     'encoder_scale', 'encoder_seed', 'encoder_motion_std', 'encoder_count'):
            if getattr(spec, name) != getattr(old, name):
                raise CoreError(f'{name} cannot change on a running robot '
                                f'({getattr(old, name)!r} -> {getattr(spec, name)!r})')
        timeout = float(spec.cmd_vel_timeout)
        if not math.isfinite(timeout):
            raise CoreError(f'command timeout must be finite [s], got {timeout}')
        resolve_params(self._model, {**self._sim.params, **dict(spec.params)})
        validate_limits(self._model, spec.limits)
        validate_noise_std(self._model, spec.noise_std)
        radius = float(spec.footprint_radius)
        if not (math.isfinite(radius) and radius >= 0.0):
            raise CoreError(f'footprint radius must be finite and >= 0 [m], got {radius}')
        self._sim.set_params(dict(spec.params))
        self._odometry.set_params(self._sim.params)
        self._sim.set_limits(spec.limits)
        self._sim.set_noise_std(spec.noise_std)
        self._use(spec)

    # --- commands ----------------------------------------------------------------------------

    @property
    def counts(self) -> EngineCounts:
        """Return what the engine decided so far (the node's diagnostics report them)."""
        return self._counts

    @counts.setter
    def counts(self, value: EngineCounts) -> None:
        self._counts = value

    @property
    def fresh(self) -> bool:
        """Whether an accepted command waits for its first tick."""
        return self._fresh

    def offer_twist(self, linear_x: float, angular_z: float, now_ns: int,
                    stamp_ns: int = 0) -> Refusal | None:
        """
        Offer a body-twist command (linear.x [m/s], angular.z [rad/s]) at the tick ``now_ns``.

        :param stamp_ns: the command's own stamp [ns]; 0: unstamped, accepted at ``now_ns``.
        :returns: None if accepted, else the Refusal.
        """
        values = (float(linear_x), float(angular_z))
        refusal = self._check_command(values)
        if refusal is None:
            try:
                u = twist_to_input(self._model, values[0], values[1], self._params,
                                   self._sim.state_list, self._sim.u_applied_list,
                                   steering_input=self._steering, dt=self._dt)
            except CoreError as exc:
                return self._refuse('non_finite', f'not mappable ({exc}): {list(values)}')
            if not all(math.isfinite(c) for c in u.tolist()):
                return self._refuse('non_finite', f'maps to a non-finite input '
                                    f'{u.tolist()}: {list(values)}')
        return refusal or self._offer(_TWIST, values, now_ns, stamp_ns)

    def _check_command(self, values: tuple[float, ...]) -> Refusal | None:
        """Refuse a command with a NaN / Inf value or one beyond ``COMMAND_BOUND``."""
        if not all(math.isfinite(v) for v in values):
            return self._refuse('non_finite', f'a NaN or Inf value: {list(values)}')
        if not all(abs(v) <= COMMAND_BOUND for v in values):
            return self._refuse('out_of_range', f'a value beyond the sanity bound '
                                f'{COMMAND_BOUND:g} (SI units): {list(values)}')
        return None

    def offer_input(self, u: Sequence[float], now_ns: int, stamp_ns: int = 0) -> Refusal | None:
        """Offer a model input (held as it is, limited by the input limits at each tick)."""
        return self._offer(_INPUT, tuple(map(float, u)), now_ns, stamp_ns)

    def offer_ackermann(self, speed: float, steering_angle: float, now_ns: int,
                        stamp_ns: int = 0) -> Refusal | None:
        """
        Offer an Ackermann command as the bicycle input (v, phi) = (speed, steering_angle).

        Checked as a command (NaN / Inf or beyond ``COMMAND_BOUND``: refused, like a twist),
        then held as the model input (input limits at each tick).

        :param stamp_ns: the command's own stamp [ns]; 0: unstamped, accepted at ``now_ns``.
        """
        values = (float(speed), float(steering_angle))
        return self._check_command(values) or self._offer(_INPUT, values, now_ns, stamp_ns)

    def offer_wheel_speeds(self, left: float, right: float, now_ns: int) -> Refusal | None:
        """
        Offer a diff_drive wheel-speed command [rad/s], mapped to the input on arrival.

        :raises CoreError: the model is not diff_drive.
        """
        left, right = float(left), float(right)
        refusal = self._check_command((left, right))
        if refusal is not None:
            return refusal
        u = wheel_speeds_to_input(self._model, left, right, self._params)
        return self._offer(_INPUT, (float(u[0]), float(u[1])), now_ns, 0)

    def _refuse(self, kind: str, text: str) -> Refusal:
        self._counts.rejected += 1
        return Refusal(kind, text)

    def _offer(self, kind: str, values: tuple[float, ...], now_ns: int,
               stamp_ns: int) -> Refusal | None:
        if not all(map(math.isfinite, values)):
            return self._refuse('non_finite', f'a NaN or Inf value: {list(values)}')
        t_ns = now_ns
        if stamp_ns:
            timeout = self._hold.timeout
            if stamp_is_stale(stamp_ns, now_ns, timeout):
                self._counts.stale += 1
                return self._refuse('stale', f'stamped {(now_ns - stamp_ns) * 1e-9:.3f} s ago, '
                                    f'older than cmd_vel_timeout ({timeout:g} s)')
            t_ns = min(stamp_ns, now_ns)
        self._take(kind, values, t_ns * 1e-9)  # values: finite floats (checked above)
        self._counts.accepted += 1
        return None

    def _take(self, kind: str, values: tuple[float, ...], t: float) -> None:
        """Hold an accepted command from t [s]: the hold, its kind, fresh (``core.rows``)."""
        self._hold.take(values, t)
        self._kind = kind
        self._fresh = True

    # --- the tick ----------------------------------------------------------------------------

    def tick(self, t_ns: int, dt: float | None = None) -> TickResult:
        """
        Step by exactly dt under the held command, its timeout evaluated at ``t_ns`` [ns].

        :param dt: this step's length [s] instead of 1 / publish_rate: the offline replay of a
            recording whose stamps are not on the node's grid steps by the recorded spacing
            (``bag.spacing``); rate limits and the step use it. The node never passes it.
        :raises CoreError: never for a command (refusals are in the result); only for an
            internal inconsistency.
        """
        step_dt = self._dt if dt is None else dt
        u_cmd, twist_clipped, timed_out = self.decide(t_ns, step_dt)
        step, refusal = self._sim.step_or_hold(u_cmd, step_dt)
        return self.complete(step, refusal, twist_clipped, timed_out)

    def advance(self, t_ns: int, dt: float | None = None) -> tuple:
        """
        Run ``tick`` and return only what the offline replay keeps of it (no ``TickResult``).

        The same decide, step and commit as ``tick`` (the same counts, odometry, collisions
        and noise draws: bit for bit the same engine afterwards); only the result is lean,
        because a replay ticks some 10^5 times and keeps a few numbers of each.

        :returns: (odom, u_applied, odom_twist, timed_out, state): ``TickResult.odom``,
            ``.u_applied``, ``.odom_twist``, ``.timed_out`` and ``.state`` of that tick.
        """
        step_dt = self._dt if dt is None else dt
        u_cmd, twist_clipped, timed_out = self.decide(t_ns, step_dt)
        step, _ = self._sim.step_or_hold(u_cmd, step_dt)
        x, u, odom, u_measured, blocked, _, _ = self._commit(step, twist_clipped, False)
        return odom, u, self._twists(x, u, odom, u_measured, blocked)[1], timed_out, x

    def run(self, times_ns: Sequence[int], dts: Sequence[float],
            feed: Callable[[int], int] | None = None, next_ns: int = NEVER) -> EngineRun:
        """
        Tick through a recording: ``advance(times_ns[i], dts[i])`` for every i, in one call.

        Before the step at t, when ``next_ns <= t``, ``feed(t)`` offers the commands received
        up to t (through ``offer_*``, ``reset``, ``teleport``: the rules are the engine's) and
        returns the next receive time (``NEVER``: none left). Between two such events the
        decision of ``decide`` is taken once while it cannot change: an input held and not
        timed out, or a twist (or the zero twist) whose mapping reads the command alone
        (``commands.twist_mapping_is_constant``) without rate limits on it; the hold is still
        asked at every step whether the command timed out, and a step of another length
        decides again. Without input limits the decided input is prepared once
        (``Simulator.prepare_step``) and integrated step after step; with them, or with a
        footprint (every step gated against the map), each step is prepared and decided as in
        ``tick``. The twists of all steps are computed at the end (``step_twists``).

        The same decisions, counts, noise draws and states as ``advance`` step by step: bit
        for bit the same rows and the same engine afterwards.

        :raises RunError: a command could not be offered or a state set (its ``t_ns``).
        """
        sim = self._sim
        held = self._hold.held
        decide, commit = self.decide, self._commit
        prepare, integrate, finish = sim.prepare_step, sim.integrate, sim.finish_step
        collide = self._radius > 0.0
        limits = sim.limits.active
        limited = self._twist_limits is not None and self._twist_limits.has_rate
        twist_once = not limited and twist_mapping_is_constant(self._model, self._steering)
        drifts = self._odometry.drifts
        # What each step committed, flat (one array each at the end).
        xs: list[float] = []
        us: list[float] = []
        odoms: list[float] = []
        measured: list[float] = []
        blocked: list[bool] = []
        timed: list[bool] = []
        add_x, add_u, add_odom, add_measured = xs.extend, us.extend, odoms.extend, \
            measured.extend
        add_blocked, add_timed = blocked.append, timed.append
        plan = None  # (held values, timed_out, dt, u_cmd, twist_clipped) while it holds
        prepared = None  # (u_cmd, dt, (u, clipped, step dt)) of the last prepared step
        t_ns = 0
        try:
            for t_ns, dt in zip(times_ns, dts):
                now = None  # what the hold gave at t_ns, once asked
                if next_ns <= t_ns:
                    next_ns = feed(t_ns)
                    plan = None
                elif plan is not None:
                    now = held(t_ns * 1e-9)
                    if now[0] is not plan[0] or now[1] != plan[1] or dt != plan[2]:
                        plan = None
                if plan is None:  # decided again (the hold asked once: ``now``)
                    u_cmd, twist_clipped, timed_out = decide(t_ns, dt, now)
                    if not collide and (twist_once or self._kind is _INPUT and not timed_out):
                        plan = (self._held[0], timed_out, dt, u_cmd, twist_clipped)
                else:
                    timed_out, u_cmd, twist_clipped = plan[1], plan[3], plan[4]
                try:  # Simulator.step_or_hold, the input prepared once while it holds
                    if prepared is not None and prepared[0] is u_cmd and prepared[1] == dt:
                        u, clipped, step_dt = prepared[2]
                    else:
                        prepared = None
                        u, clipped, step_dt = prepared_step = prepare(u_cmd, dt)
                        if not limits:
                            prepared = (u_cmd, dt, prepared_step)
                    step = finish(integrate(u, step_dt), u, clipped, step_dt)
                except CoreError as exc:
                    step, _ = sim.hold_after_refusal(exc, dt)
                x, u, odom, u_measured, block, _, _ = commit(step, twist_clipped, False)
                add_x(x)
                add_u(u)
                add_odom(odom)
                if drifts:
                    add_measured(u_measured)
                if collide:
                    add_blocked(block)
                add_timed(timed_out)
        except CoreError as err:
            raise RunError(str(err), t_ns) from None
        n, m = self._model.n_states, self._model.n_inputs
        x = np.array(xs, dtype=float).reshape(-1, n)
        u = np.array(us, dtype=float).reshape(-1, m)
        odom = np.array(odoms, dtype=float).reshape(-1, n)
        # Without encoder errors the odometry measures the applied input (WheelOdometry).
        u_measured = np.array(measured, dtype=float).reshape(-1, m) if drifts else u
        _, odom_twist = step_twists(self._model, x, u, odom, u_measured,
                                    np.array(blocked if collide else [False] * len(x),
                                             dtype=bool), self._params)
        return EngineRun(odom, x, u, odom_twist, np.array(timed, dtype=bool))

    # ``tick`` in two halves around the step, so that core.fleet can step many robots' decided
    # inputs in one batch and still give each robot exactly this tick:
    # decide (hold, timeout, twist limits, mapping) -> step -> complete (counts, result).

    def decide(self, t_ns: int, dt: float | None = None, held: tuple | None = None) -> tuple:
        """
        Decide the input of the tick ``t_ns``: the part of ``tick`` before the step.

        :param dt: the step's length [s] the rate limits use (default 1 / publish_rate).
        :param held: what the hold gave at ``t_ns`` (``CommandHold.held``), when the caller has
            just asked it (``run``); None asks it here.

        :returns: (u_cmd, twist_clipped, timed_out): the model input to step (before the input
            limits), whether the twist limits changed the command, whether the hold timed out.
        """
        self._held = values, timed_out = self._hold.held(t_ns * 1e-9) if held is None else held
        if timed_out and not self._timed_out:
            self._counts.timeouts += 1
        self._timed_out = timed_out
        sim = self._sim
        # Where the robot stays if the world refuses the step (only with a footprint).
        self._before = sim.state if self._radius > 0.0 else None
        self._step_dt = self._dt if dt is None else dt  # what the odometry integrates over
        if self._kind is _INPUT and not timed_out:
            return values, False, timed_out
        # A twist; or no command yet, or timed out: a zero twist.
        u_cmd, twist_clipped = limited_twist_to_input(
            self._model, float(values[0]), float(values[1]), self._params, sim.state_list,
            sim.u_applied_list, twist_limits=self._twist_limits, steering_input=self._steering,
            dt=self._dt if dt is None else dt)
        return u_cmd, twist_clipped, timed_out

    @property
    def footprint(self) -> tuple[list[float], list[float], float] | None:
        """
        Return (position before the step, after it, radius) between decide and complete.

        None without a footprint. core.fleet gates the robots' steps against each other with it.
        """
        if self._before is None:
            return None
        return self._before[:2].tolist(), self._sim.state_list[:2], self._radius

    def complete(self, step, refusal, twist_clipped: bool, timed_out: bool,
                 refused_by_others: bool = False) -> TickResult:
        """
        Count and report a stepped tick: the part of ``tick`` after the step.

        :param step: the ``StepResult`` of the step (or hold) under the decided input.
        :param refusal: the CoreError that refused the decided input, or None.
        :param refused_by_others: the step would take the footprint into another robot's
            (``core.fleet``'s verdict): it is not taken, as one into the map.
        """
        x, u, odom, u_measured, blocked, clipped, fresh = self._commit(
            step, twist_clipped, refused_by_others)
        twist, odom_twist = self._twists(x, u, odom, u_measured, blocked)
        return TickResult(x, u, twist, clipped, timed_out, refusal, fresh, self.epoch, odom,
                          odom_twist, blocked, self._odometry.map_to_odom)

    def _commit(self, step, twist_clipped: bool, refused_by_others: bool) -> tuple:
        """
        Gate, count and measure a stepped tick (``complete`` and ``advance`` share it).

        :returns: (x, u, odom, u_measured, blocked, clipped, fresh).
        """
        counts = self._counts
        sim = self._sim
        blocked = False
        if self._before is not None and (refused_by_others or (
                self._grid is not None and not gate_steps(
                    self._grid, self._before[:2], sim.state[:2], self._radius)[0])):
            # The footprint would reach into an occupied cell: the step is not taken; the
            # command and the applied input (rate limits) go on.
            sim.set_state(self._before)
            blocked = True
            counts.collisions += 1
        clipped = step.clipped or twist_clipped
        fresh = self.count_step(clipped)
        x = sim.state_list
        u = step.u_applied_list
        odom, u_measured = self._odometry.update(x, u, self._step_dt, moved=not blocked)
        return x, u, odom, u_measured, blocked, clipped, fresh

    def count_step(self, clipped: bool) -> bool:
        """
        Count a step taken (clipped or not); return whether its command was fresh.

        The rule is ``step_counts``, which the fleet's array path applies to its rows.
        """
        counts = self._counts
        fresh = self._fresh
        if clipped:
            limited, clipped_command = step_counts(True, fresh)
            counts.limited_ticks += limited
            counts.clipped += clipped_command
        self._fresh = False
        counts.steps += 1
        return fresh

    def _twists(self, x: list[float], u: list[float], odom: list[float],
                u_measured: list[float], blocked: bool) -> tuple:
        """Return (true body twist, the odometry's) of a committed tick; zero if blocked."""
        return step_twists(self._model, x, u, odom, u_measured, blocked, self._params)

    @property
    def simulator(self) -> Simulator:
        """Return the robot's ``Simulator`` (for a batch stepper; configure through here)."""
        return self._sim

    # --- state -------------------------------------------------------------------------------

    @property
    def model(self):
        """Return the ``core.models.Model`` simulated."""
        return self._model

    @property
    def params(self) -> dict:
        """Return the model parameters in use (a copy)."""
        return dict(self._params)

    @property
    def dt(self) -> float:
        """Return the step [s]."""
        return self._dt

    @property
    def state(self) -> list[float]:
        """Return the current (true, map-frame) state."""
        return self._sim.state.tolist()

    @property
    def odom_state(self) -> list[float]:
        """Return the wheel odometry's state in the odom frame."""
        return self._odometry.state(self._sim.state.tolist())

    @property
    def map_to_odom(self) -> tuple[float, float, float]:
        """Return the map -> odom transform (x [m], y [m], yaw [rad])."""
        return self._odometry.map_to_odom

    @property
    def odometry_drifts(self) -> bool:
        """Whether the odometry integrates measured inputs (encoder errors on)."""
        return self._odometry.drifts

    def set_grid(self, grid: OccupancyGrid | None) -> None:
        """Use this occupancy grid for the footprint's collisions (None: no map)."""
        self._grid = grid

    @property
    def u_applied(self) -> list[float]:
        """Return the input applied over the last step (zeros before the first)."""
        return self._sim.u_applied.tolist()

    @property
    def timed_out(self) -> bool:
        """Whether the last tick found the held command timed out."""
        return self._timed_out

    def reset(self, x: Sequence[float] | None = None) -> list[float]:
        """
        Put the robot at state ``x`` (default ``spec.x0``) at rest; count a reset epoch.

        The held command is dropped (the robot stays at rest until a new command), the applied
        input is zero (the next rate limit starts from rest); the noise stream goes on. The
        odometry restarts there too, with map -> odom the identity.

        :returns: the state set.
        :raises CoreError: an invalid state (nothing changed).
        """
        self._at_rest(self.spec.x0 if x is None else x)
        self._odometry.start(self.state)
        return self.state

    def _at_rest(self, x: Sequence[float]) -> None:
        self._sim.reset(x)
        self._hold.clear()
        self._kind = None
        self._fresh = False
        self._timed_out = False
        self.epoch += 1

    def _pose_state(self, x: float, y: float, yaw: float) -> list[float]:
        return [float(x), float(y), float(yaw)] + [0.0] * (self._model.n_states - 3)

    def teleport(self, x: float, y: float, yaw: float) -> list[float]:
        """
        Put the robot at pose (x [m], y [m], yaw [rad]) of the odom frame at rest, as ``reset``.

        The odometry reads that pose; map -> odom is kept, so the true pose moves with it.

        :returns: the true (map-frame) state set.
        """
        odom = self._pose_state(x, y, yaw)
        self._at_rest(self._odometry.in_map(odom))
        self._odometry.start(self.state, keep_map_to_odom=True)
        return self.state

    def place_in_map(self, x: float, y: float, yaw: float) -> list[float]:
        """
        Put the robot at pose (x [m], y [m], yaw [rad]) of the map frame at rest.

        The odometry does not jump (REP-105): map -> odom takes the difference, as a
        localizer's correction would (nav2_loopback_sim's initialpose in the map frame).

        :returns: the true state set.
        """
        before = self.state
        self._at_rest(self._pose_state(x, y, yaw))
        self._odometry.place(self.state, before)
        return self.state

    def shift_clock(self, delta_ns: int) -> None:
        """Move the held command's time by a clock jump of ``delta_ns``, keeping its age."""
        self._hold.shift(delta_ns * 1e-9)

    # --- a replay that starts mid-run ------------------------------------------------------

    def set_u_applied(self, u: Sequence[float]) -> None:
        """Set the input the next rate limits start from (the node's last applied input)."""
        self._sim.set_u_applied(u)

    def skip_noise_draws(self, count: int) -> None:
        """
        Advance the noise stream by ``count`` steps' draws, state and input kept.

        For a recording that starts after the node had made ``count`` steps: one draw per
        step, so the next tick draws what the node's did.
        """
        x, u = self._sim.state, self._sim.u_applied
        zero = [0.0] * self._model.n_inputs
        for _ in range(count):
            self._sim.step(zero, self._dt)
        self._sim.reset(x)
        self._sim.set_u_applied(u)
