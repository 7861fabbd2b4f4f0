"""
A fleet of robots ticked together: one batch per (model, method) group, rules on arrays.

``FleetEngine`` owns one ``TickEngine`` per named robot and ticks them all at one stamp. The
robots of a group (same model, method and dt) are one batch: every per-robot rule of the tick
(the hold and its timeout, twist limits, mapping, input limits, the input domain, noise,
heading wrap) is evaluated on arrays with one row per robot (``_tick_rows``), through the
single robot's own rule functions, written elementwise (``simulator.hold_expiry``,
``limits.limit_twist``, ``limits.limit_input``, ``commands.wheel_speeds``,
``commands.yaw_rate_steering``, ``simulator.noise_increment``, ``integrators.wrap_angle``),
and the robots are advanced by ONE core call on a (B, n) state with (B, m) inputs, per-robot
model parameters as (B,) arrays; each robot's limits, timeout, noise generator and seed are
its own row. Robots with a footprint, odometry errors or a moved map -> odom take the robot-by-
robot parts of their engine (``TickEngine.decide``, ``Simulator.prepare_step`` /
``finish_step``, ``TickEngine.complete``) around the same batched integration.

A robot in a fleet ticks bit for bit as the same robot alone in a ``TickEngine`` fed the same
commands (test_core_fleet proves it, noise included): the batched formulas are the single-robot
ones elementwise (numpy's float64 sin and cos are libm's; the bicycle's exact step takes
math.tan per robot, as ``Model.exact_scalar`` does, because numpy's SIMD tan may differ from
libm's in the last bit). A robot whose batched step is refused (a non-finite result) falls
back, alone, to ``Simulator.hold_after_refusal``: the last applied input, else a hold, as
``step_or_hold`` does.

Robots with a footprint (``RobotSpec.footprint_radius``) do not drive into each other: after
the step, ``core.world.gate_steps`` over all of them refuses a step that would make two discs
overlap deeper (each robot's ``complete`` then keeps it where it was, as a step into the map).

Robots are added (at ``spec.x0`` or a given state, at rest) and removed between ticks; a robot
is configured, commanded, reset or teleported through its engine (``fleet[name]``). Not
thread-safe, like the engine.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
import math

import numpy as np

from .commands import speed_step_acceleration, wheel_speeds, yaw_rate_steering
from .engine import _INPUT, RobotSpec, TickEngine, TickResult
from .errors import CoreError
from .integrators import _advance, wrap_angle
from .limits import limit_input, limit_twist
from .models import arc_displacement, body_velocity, body_velocity_scalar, Model
from .simulator import hold_expiry, noise_increment
from .world import gate_steps

_NAN = math.nan
_NO_TWIST_LIMITS = (_NAN,) * 6
_IDENTITY = (0.0, 0.0, 0.0)
#: Models whose per-robot rules the fleet evaluates on arrays (the others robot by robot).
_ROW_MODELS = ('unicycle', 'diff_drive', 'bicycle', 'unicycle_dynamic')

__all__ = ['FleetEngine', 'batch_step']


def _libm_tan(values: np.ndarray) -> np.ndarray:
    """math.tan elementwise (libm's, as ``Model.exact_scalar`` uses); NaN where it raises."""
    out = []
    for v in values.tolist():
        try:
            out.append(math.tan(v))
        except (ValueError, OverflowError):
            out.append(math.nan)
    return np.array(out)


def batch_step(model: Model, method: str, x: np.ndarray, u: np.ndarray, dt: float,
               p: Mapping) -> np.ndarray:
    """
    Advance a batch of states (B, n) under inputs (B, m) by dt: the fleet's one core call.

    Bit for bit, row by row, what ``Simulator.step`` integrates for one robot (before noise and
    heading wrap): ``model.exact`` or the generic integrator, with the bicycle's exact yaw rate
    taken through libm's tan. ``p`` maps each parameter to a float (shared) or a (B,) array
    (per robot). Unchecked and autonomous models only (``FleetEngine`` validates); a step
    that overflows gives NaN or Inf in its row, not an error.
    """
    with np.errstate(over='ignore', invalid='ignore', divide='ignore'):
        if method == 'exact' and model.name == 'bicycle':
            v = u[:, 0]
            omega = v * _libm_tan(u[:, 1]) / p['wheelbase']
            dx, dy, dtheta = arc_displacement(x[:, 2], v, omega, dt)
            return np.stack((x[:, 0] + dx, x[:, 1] + dy, x[:, 2] + dtheta), axis=1)
        return _advance(model, method, x, u, dt, p)


class FleetEngine:
    """
    Named robots ticking together (see the module docstring).

    :param specs: robot name -> RobotSpec, in the order results are reported.
    :param min_batch: a group of fewer robots steps robot by robot (``Simulator.step_or_hold``
        on plain floats, the same bits), where building the batch costs more than it saves.
    :param min_rows: a group of fewer robots (that could) takes its rules robot by robot
        around the batched integration, not on arrays (``_tick_rows``), for the same reason.
    :raises CoreError: a spec does not build a TickEngine, or its model is time-varying.
    """

    MIN_BATCH = 4
    MIN_ROWS = 24

    def __init__(self, specs: Mapping[str, RobotSpec] | None = None, *,
                 min_batch: int = MIN_BATCH, min_rows: int = MIN_ROWS) -> None:
        self._engines: dict[str, TickEngine] = {}
        self.min_batch = int(min_batch)
        self.min_rows = int(min_rows)
        self._groups: list | None = None
        for name, spec in (specs or {}).items():
            self.add(name, spec)

    # --- membership --------------------------------------------------------------------------

    def add(self, name: str, spec: RobotSpec, *,
            x0: Sequence[float] | None = None) -> TickEngine:
        """
        Add a robot at ``x0`` (default ``spec.x0``), at rest; it ticks from the next tick.

        :returns: its engine.
        :raises CoreError: the name is taken, or the spec is invalid (nothing added).
        """
        if name in self._engines:
            raise CoreError(f'robot {name!r} is already in the fleet')
        return self.insert(name, TickEngine(spec, x0=x0))

    def insert(self, name: str, engine: TickEngine) -> TickEngine:
        """
        Add a robot's engine as it is (state, hold, noise stream); it ticks from the next tick.

        The offline fleet replay (``bag.fleet_replay``) puts in each robot's engine prepared
        at its recorded start; ``add`` builds a fresh one.

        :returns: the engine.
        :raises CoreError: the name is taken, or the model is time-varying (nothing added).
        """
        if name in self._engines:
            raise CoreError(f'robot {name!r} is already in the fleet')
        if engine.model.time_varying:
            raise CoreError(f'robot {name!r}: a fleet steps autonomous models only')
        self._engines[name] = engine
        self._groups = None
        return engine

    def remove(self, name: str) -> TickEngine:
        """
        Remove a robot; the others tick on undisturbed.

        :returns: its engine.
        :raises CoreError: no robot of that name.
        """
        try:
            engine = self._engines.pop(name)
        except KeyError:
            raise CoreError(f'no robot {name!r} in the fleet') from None
        self._groups = None
        return engine

    def __getitem__(self, name: str) -> TickEngine:
        """Return the engine of robot ``name`` (KeyError if absent)."""
        return self._engines[name]

    def __contains__(self, name: object) -> bool:
        """Whether a robot of that name is in the fleet."""
        return name in self._engines

    def __iter__(self) -> Iterator[str]:
        """Iterate over the robots' names, in order."""
        return iter(self._engines)

    def __len__(self) -> int:
        """Return the number of robots."""
        return len(self._engines)

    @property
    def names(self) -> list[str]:
        """Return the robots' names, in order."""
        return list(self._engines)

    def groups(self) -> list[tuple[tuple[str, str, float], list[str]]]:
        """Return the batches: ((model, method, dt), robot names) in order of first robot."""
        if self._groups is None:
            groups: dict[tuple, list[str]] = {}
            for name, engine in self._engines.items():
                key = (engine.model.name, engine.simulator.method, engine.dt)
                groups.setdefault(key, []).append(name)
            self._groups = list(groups.items())
        return self._groups

    # --- the tick ----------------------------------------------------------------------------

    def tick(self, t_ns: int, dt: float | None = None) -> dict[str, TickResult]:
        """
        Tick every robot at ``t_ns`` [ns]: one batched integration per group.

        :param dt: this step's length [s] instead of each robot's 1 / publish_rate, as
            ``TickEngine.tick``'s: the offline replay of recorded stamps off the node's grid
            (``bag.spacing``). The node never passes it.
        :returns: robot name -> its TickResult, in the fleet's order.
        """
        results: dict[str, TickResult] = {}
        pending: list = []  # (name, engine, step, refusal, twist_clipped, timed_out)
        for (_, method, group_dt), names in self.groups():
            self._tick_group(names, method, group_dt if dt is None else dt, t_ns, results,
                             pending)
        refused = self._refused_by_others(pending)
        for item, other in zip(pending, refused):
            name, engine, *rest = item
            results[name] = engine.complete(*rest, refused_by_others=other)
        return {name: results[name] for name in self._engines}

    @staticmethod
    def _refused_by_others(pending: list) -> list[bool]:
        """
        Gate the stepped robots' footprints against each other (``core.world.gate_steps``).

        Only robots with a footprint take part; without two of them nothing is refused.
        """
        prints = [item[1].footprint for item in pending]
        index = [k for k, p in enumerate(prints) if p is not None]
        refused = [False] * len(pending)
        if len(index) < 2:
            return refused
        taken = gate_steps(None, [prints[k][0] for k in index], [prints[k][1] for k in index],
                           [prints[k][2] for k in index])
        for k, ok in zip(index, taken.tolist()):
            refused[k] = not ok
        return refused

    def _tick_group(self, names: list[str], method: str, dt: float, t_ns: int,
                    results: dict, pending: list) -> None:
        engines = self._engines
        if len(names) < self.min_batch:
            for name in names:  # TickEngine.tick up to its complete, which the fleet calls
                engine = engines[name]
                u_cmd, twist_clipped, timed_out = engine.decide(t_ns, dt)
                step, refusal = engine.simulator.step_or_hold(u_cmd, dt)
                pending.append((name, engine, step, refusal, twist_clipped, timed_out))
            return
        rows = [name for name in names if self._in_rows(engines[name])] \
            if len(names) >= self.min_rows else []
        if rows and len(rows) >= max(self.min_batch, self.min_rows):
            with np.errstate(over='ignore', invalid='ignore', divide='ignore'):
                self._tick_rows(rows, method, dt, t_ns, results, pending)
            if len(rows) == len(names):
                return
            chosen = set(rows)
            names = [name for name in names if name not in chosen]
        prepared = []  # (name, engine, u, clipped, twist_clipped, timed_out)
        states = []
        inputs = []
        for name in names:
            engine = engines[name]
            u_cmd, twist_clipped, timed_out = engine.decide(t_ns, dt)
            sim = engine.simulator
            try:
                u, clipped, _ = sim.prepare_step(u_cmd, dt)
            except CoreError as exc:
                step, refusal = sim.hold_after_refusal(exc, dt)
                pending.append((name, engine, step, refusal, twist_clipped, timed_out))
                continue
            prepared.append((name, engine, u, clipped, twist_clipped, timed_out))
            states.append(sim.state_list)
            inputs.append(u)
        if not prepared:
            return
        model = prepared[0][1].model
        rows = batch_step(model, method, np.array(states), np.array(inputs), dt,
                          self._params(model, [item[1] for item in prepared])).tolist()
        for (name, engine, u, clipped, twist_clipped, timed_out), x in zip(prepared, rows):
            sim = engine.simulator
            try:
                step, refusal = sim.finish_step(x, u, clipped, dt), None
            except CoreError as exc:
                step, refusal = sim.hold_after_refusal(exc, dt)
            pending.append((name, engine, step, refusal, twist_clipped, timed_out))

    @staticmethod
    def _in_rows(engine: TickEngine) -> bool:
        """Whether this tick of the robot is evaluated on arrays (``_tick_rows``)."""
        odometry = engine._odometry
        return engine._radius == 0.0 and odometry._sim is None and \
            odometry.map_to_odom == _IDENTITY and engine._model.name in _ROW_MODELS

    def _tick_rows(self, names: list[str], method: str, dt: float, t_ns: int, results: dict,
                   pending: list) -> None:
        """
        Tick a group's robots with every rule evaluated on arrays, one row per robot.

        The rules are the single robot's own functions, called on (B,) / (B, m) arrays: the
        hold's timeout (``simulator.hold_expiry``), the twist limits (``limits.limit_twist``),
        the mapping (``commands``), the input limits (``limits.limit_input``), the model's
        input domain, the integration (``batch_step``), the noise (``simulator.
        noise_increment``, each robot's own generator drawing its own row) and the heading
        wrap; then each robot's engine and Simulator take their row. Robots without a
        footprint, without odometry errors and with map -> odom the identity (``_in_rows``).
        A robot whose command or step the core refuses finishes robot by robot, as
        ``Simulator.step_or_hold`` does (the last applied input, else a hold).
        """
        engines = [self._engines[name] for name in names]
        sims = [e._sim for e in engines]
        holds = [e._hold for e in engines]
        model = engines[0].model
        mname = model.name
        m = model.n_inputs
        p = self._params(model, engines)
        x = np.array([s._x for s in sims])
        u_prev = np.array([s._u for s in sims])
        # --- decide: the hold and its timeout (TickEngine.decide, CommandHold.current) ---
        has = np.array([h._u is not None for h in holds])
        held = np.array([h._u if h._u is not None else (0.0, 0.0) for h in holds], dtype=float)
        age = t_ns * 1e-9 - np.array([h._t if h._t is not None else 0.0 for h in holds])
        timeout = np.array([h.timeout for h in holds])
        expired, timed_out = hold_expiry(age, timeout, np.array([h._expired_after
                                                                 for h in holds]))
        timed_out &= has
        values = np.where((has & ~timed_out)[:, None], held, 0.0)
        as_input = np.array([e._kind is _INPUT for e in engines]) & ~timed_out
        # A twist; or no command yet, or timed out: a zero twist (limited, then mapped).
        lin, ang = values[:, 0], values[:, 1]
        bounds = [e._twist_limits.bounds if e._twist_limits is not None else _NO_TWIST_LIMITS
                  for e in engines]
        twist_clipped = np.zeros(len(names), dtype=bool)
        if any(b is not _NO_TWIST_LIMITS for b in bounds):
            bounds = np.array(bounds, dtype=float).T
            prev = None
            if np.any(bounds[4:] == bounds[4:]):  # an acceleration bound: the applied twist
                if mname == 'bicycle':  # np.tan one robot at a time, as for one robot
                    prev = np.array([body_velocity_scalar(model, xi, ui, s._params)
                                     for xi, ui, s in zip(x.tolist(), u_prev.tolist(), sims)])
                    prev = (prev[:, 0], prev[:, 2])
                else:
                    v_prev, _, w_prev = body_velocity(model, x, u_prev, p)
                    prev = (v_prev, w_prev)
            has_rate = np.array([e._twist_limits is not None and e._twist_limits.has_rate
                                 for e in engines])
            lin_l, ang_l, twist_clipped = limit_twist(
                lin, ang, None if prev is None else np.where(has_rate, prev[0], _NAN),
                None if prev is None else np.where(has_rate, prev[1], _NAN), dt, bounds)
            lin, ang = lin_l, ang_l
        if mname == 'unicycle':
            mapped = np.stack((lin, ang), axis=1)
        elif mname == 'diff_drive':
            omega_l, omega_r = wheel_speeds(lin, ang, p)
            mapped = np.stack((omega_r, omega_l), axis=1) + np.zeros((len(names), 1))
        elif mname == 'bicycle':
            angle = np.array([e._steering == 'angle' for e in engines])
            phi = np.where(angle, ang, yaw_rate_steering(lin, ang, p['wheelbase'],
                                                         u_prev[:, 1]))
            mapped = np.stack((lin, phi), axis=1)
        else:  # unicycle_dynamic
            mapped = np.stack((ang, speed_step_acceleration(lin, x[:, 3], dt)), axis=1)
        twist_clipped &= ~as_input
        u_cmd = np.where(as_input[:, None], values[:, :m], mapped)
        # --- the decision's bookkeeping (TickEngine.decide) ---
        for e, h, exp, out in zip(engines, holds, expired.tolist(), timed_out.tolist()):
            h._expired_after = exp
            if out and not e._timed_out:
                e.counts.timeouts += 1
            e._timed_out = out
            e._before = None
        # --- prepare (Simulator.prepare_step): input limits, the model's domain ---
        ok = np.isfinite(u_cmd).all(axis=1)
        u = u_cmd
        clipped = np.zeros(len(names), dtype=bool)
        on = np.array([s._limits_on for s in sims])
        if on.any():
            lower = np.array([s.limits.lower for s in sims])
            upper = np.array([s.limits.upper for s in sims])
            rate = np.array([s.limits.rate for s in sims])
            limited = limit_input(u_cmd, u_prev, lower, upper, rate, dt)
            u = np.where(on[:, None], limited, u_cmd)
            clipped = (u != u_cmd).any(axis=1)
        for j, lo, hi in sims[0]._domain:
            ok &= (lo < u[:, j]) & (u[:, j] < hi)
        # --- integrate, check, noise, wrap (Simulator.finish_step) ---
        x_new = np.full_like(x, _NAN)
        if ok.any():
            x_new[ok] = batch_step(model, method, x[ok], u[ok], dt,
                                   {k: v[ok] if isinstance(v, np.ndarray) else v
                                    for k, v in p.items()})
        finite = np.isfinite(x_new).all(axis=1)
        noisy = [k for k, s in enumerate(sims) if s._noise_on and finite[k]]
        if noisy:
            draws = np.array([sims[k].noise_draw() for k in noisy])
            std = np.array([sims[k].noise_std for k in noisy])
            x_new[noisy] = noise_increment(x_new[noisy], std, math.sqrt(dt), draws)
            finite = np.isfinite(x_new).all(axis=1)
        hi_ = model.heading_index
        if hi_ is not None:
            x_new[:, hi_] = wrap_angle(x_new[:, hi_])
        ok &= finite
        # --- commit and complete (Simulator.finish_step, TickEngine.complete) ---
        if mname == 'bicycle':  # np.tan one robot at a time, as TickEngine.complete does
            twists = [body_velocity_scalar(model, xi, ui, s._params)
                      for xi, ui, s in zip(x_new.tolist(), u.tolist(), sims)]
        else:
            vx, vy, wz = body_velocity(model, x_new, u, p)
            twists = list(zip(vx.tolist(), vy.tolist(), wz.tolist()))
        cmd_rows = u_cmd.tolist()
        for k, (name, e, s, xi, ui, tw, good, cl, tcl, out) in enumerate(zip(
                names, engines, sims, x_new.tolist(), u.tolist(), twists, ok.tolist(),
                clipped.tolist(), twist_clipped.tolist(), timed_out.tolist())):
            if not good:  # refused: robot by robot, with the refusal's own message
                try:
                    s.prepare_step(cmd_rows[k], dt)
                    s._check_finite([_NAN], dt, ui)
                except CoreError as exc:
                    step, refusal = s.hold_after_refusal(exc, dt)
                pending.append((name, e, step, refusal, tcl, out))
                continue
            s._x = xi
            s._u = ui
            s.ticks += 1
            s.time += dt
            clip = cl or tcl
            fresh = e.count_step(clip)
            results[name] = TickResult(xi, ui, tw, clip, out, None, fresh, e.epoch, list(xi),
                                       tw, False, (0.0, 0.0, 0.0))

    @staticmethod
    def _params(model: Model, engines: list[TickEngine]) -> dict:
        """Return the group's parameters: a float where all robots agree, else a (B,) array."""
        params = [engine._sim._params for engine in engines]  # read only: no copies
        out = {}
        for key in model.param_defaults:
            values = [p[key] for p in params]
            first = values[0]
            out[key] = first if all(v == first for v in values) else np.array(values)
        return out

    # --- all robots --------------------------------------------------------------------------

    def reset(self) -> None:
        """Reset every robot to its ``spec.x0`` at rest (``TickEngine.reset``)."""
        for engine in self._engines.values():
            engine.reset()
