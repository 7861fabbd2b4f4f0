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
its own row.

The robots on arrays keep their per-tick state in the group's arrays (``core.rows.Rows``):
each one's engine is a view onto its row (state, applied input, held command, flags, counts),
its per-robot parameters gathered into arrays once per configuration, so a tick of them is
array operations with no per-robot Python (in the common case: no noise, no refusal). The
tick's results are arrays too (``FleetTick``: a robot's ``TickResult`` is built when asked
for; the node reads ``rows`` / ``column``). Robots with a footprint, odometry errors or a
moved map -> odom take the robot-by-robot parts of their engine (``TickEngine.decide``,
``Simulator.prepare_step`` / ``finish_step``, ``TickEngine.complete``) around the same
batched integration; they leave their row when that happens and take one again when it no
longer does (``rows.eligible``; the groups are laid out again at the next tick, as after an
add, remove or ``reorder``).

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
from .engine import RobotSpec, step_counts, TickEngine, TickResult
from .errors import CoreError
from .integrators import _advance, wrap_angle
from .limits import limit_input, limit_twist
from .models import arc_displacement, body_velocity, body_velocity_scalar, Model
from .rows import bound, eligible, INPUT_KIND, Rows, RowsResult, unbind
from .simulator import hold_expiry, noise_increment
from .world import gate_steps

_NAN = math.nan

__all__ = ['FleetEngine', 'FleetTick', 'batch_step']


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


class FleetTick(Mapping):
    """
    One fleet tick's results: robot name -> ``TickResult``, in the fleet's order.

    A robot ticked on arrays gets its TickResult built when it is first asked for; the node
    reads the tick as arrays instead (``rows``, ``column``), one row per robot in the fleet's
    order, without a per-robot object. ``alone`` holds the robots whose tick was completed
    robot by robot (a footprint, odometry errors, a refused step ...): only they can have a
    refusal or a blocked step.
    """

    def __init__(self, names: list[str], positions: dict[str, int],
                 alone: dict[str, TickResult], blocks: list[RowsResult]) -> None:
        """Keep the tick's results (``FleetEngine.tick`` builds it)."""
        self._names = names
        self._positions = positions
        self.alone = alone
        self._blocks = blocks
        self._built: dict[str, TickResult] = {}

    def __getitem__(self, name: str) -> TickResult:
        """Return the robot's TickResult (KeyError if it did not tick)."""
        result = self.alone.get(name) or self._built.get(name)
        if result is not None:
            return result
        for block in self._blocks:
            k = block.index.get(name)
            if k is not None:
                result = self._built[name] = block.result(k)
                return result
        raise KeyError(name)

    def __iter__(self) -> Iterator[str]:
        """Iterate over the robots' names, in the fleet's order."""
        return iter(self._names)

    def __len__(self) -> int:
        """Return the number of robots ticked."""
        return len(self._names)

    def rows(self, field: str, width: int) -> np.ndarray:
        """
        Return a TickResult field of every robot as an (N, width) array, the fleet's order.

        ``field``: 'state', 'odom', 'u_applied', 'twist' or 'odom_twist'; its first ``width``
        entries (NaN beyond a robot's own length).
        """
        out = np.full((len(self._names), width), _NAN)
        for block in self._blocks:
            values = block.array(field)[:, :width]
            out[block.positions, :values.shape[1]] = values
        positions = self._positions
        for name, result in self.alone.items():
            values = getattr(result, field)[:width]
            out[positions[name], :len(values)] = values
        return out

    def column(self, field: str) -> np.ndarray:
        """Return a scalar TickResult field ('fresh', 'epoch', 'clipped', 'timed_out'), (N,)."""
        out = np.zeros(len(self._names), dtype=np.int64 if field == 'epoch' else bool)
        for block in self._blocks:
            out[block.positions] = block.array(field)
        positions = self._positions
        for name, result in self.alone.items():
            out[positions[name]] = getattr(result, field)
        return out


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
        # The layout: ((model, method, dt), names, Rows or None, names ticked robot by robot)
        # per group; None: laid out again at the next tick (a robot added, removed, reordered
        # or leaving the array path).
        self._groups: list | None = None
        self._rows: list[Rows] = []
        self._names: list[str] = []
        self._positions: dict[str, int] = {}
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
        if bound(engine):
            raise CoreError(f'robot {name!r}: its engine is in another fleet')
        self._engines[name] = engine
        self._groups = None
        return engine

    def remove(self, name: str) -> TickEngine:
        """
        Remove a robot; the others tick on undisturbed.

        :returns: its engine (a plain TickEngine again, holding its own state).
        :raises CoreError: no robot of that name.
        """
        try:
            engine = self._engines.pop(name)
        except KeyError:
            raise CoreError(f'no robot {name!r} in the fleet') from None
        if bound(engine):
            unbind(engine)
        self._groups = None
        return engine

    def reorder(self, names: Sequence[str]) -> None:
        """
        Put the robots in this order (every robot's name once): the order of ``tick``'s results.

        :raises CoreError: the names are not the fleet's robots.
        """
        names = list(names)
        if names == self._names and self._groups is not None:
            return
        if sorted(names) != sorted(self._engines):
            raise CoreError('a new order must name every robot of the fleet once')
        self._engines = {name: self._engines[name] for name in names}
        self._groups = None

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
        return [(key, names) for key, names, _, _ in self._layout()]

    def _layout(self) -> list:
        """
        Return the groups, laying them out first if needed (``_groups``).

        In a group of at least ``min_rows`` (and ``min_batch``) robots, those that can tick on
        arrays (``rows.eligible``) get a row of the group's ``Rows`` (their engines become
        views onto it), if there are at least as many of them; the others tick robot by robot
        around a batched integration.
        """
        if self._groups is not None:
            return self._groups
        engines = self._engines
        groups: dict[tuple, list[str]] = {}
        for name, engine in engines.items():
            key = (engine.model.name, engine.simulator.method, engine.dt)
            groups.setdefault(key, []).append(name)
        positions = {name: i for i, name in enumerate(engines)}
        least = max(self.min_batch, self.min_rows)
        layout = []
        rows_list = []
        for key, names in groups.items():
            rows, others = None, names
            if len(names) >= least:
                chosen = [name for name in names if eligible(engines[name])]
                if len(chosen) >= least:
                    rows = Rows(self, chosen, [engines[name] for name in chosen],
                                [positions[name] for name in chosen], self._params)
                    rows_list.append(rows)
                    taken = set(chosen)
                    others = [name for name in names if name not in taken]
            layout.append((key, names, rows, others))
        for rows in self._rows:
            rows.release()  # robots no longer on arrays
        self._rows = rows_list
        self._names = list(engines)
        self._positions = positions
        self._groups = layout
        return layout

    def _stale(self, layout: list) -> bool:
        """Whether a robot ticked robot by robot could now take a row (laid out again)."""
        least = max(self.min_batch, self.min_rows)
        engines = self._engines
        for _, names, rows, others in layout:
            if others and len(names) >= least:
                count = sum(1 for name in others if eligible(engines[name]))
                if count and (rows is not None or count >= least):
                    return True
        return False

    # --- the tick ----------------------------------------------------------------------------

    def tick(self, t_ns: int, dt: float | None = None) -> FleetTick:
        """
        Tick every robot at ``t_ns`` [ns]: one batched integration per group.

        :param dt: this step's length [s] instead of each robot's 1 / publish_rate, as
            ``TickEngine.tick``'s: the offline replay of recorded stamps off the node's grid
            (``bag.spacing``). The node never passes it.
        :returns: robot name -> its TickResult, in the fleet's order (a ``FleetTick``).
        """
        layout = self._layout()
        if self._stale(layout):
            self._groups = None
            layout = self._layout()
        pending: list = []  # (name, engine, step, refusal, twist_clipped, timed_out)
        blocks: list[RowsResult] = []
        for (_, method, group_dt), names, rows, others in layout:
            step_dt = group_dt if dt is None else dt
            if rows is not None:
                with np.errstate(over='ignore', invalid='ignore', divide='ignore'):
                    blocks.append(self._tick_rows(rows, method, step_dt, t_ns,
                                                  pending))
            if others:
                self._tick_group(others, len(names) < self.min_batch, method, step_dt, t_ns,
                                 pending)
        refused = self._refused_by_others(pending)
        alone: dict[str, TickResult] = {}
        for item, other in zip(pending, refused):
            name, engine, *rest = item
            alone[name] = engine.complete(*rest, refused_by_others=other)
        return FleetTick(self._names, self._positions, alone, blocks)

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

    def _tick_group(self, names: list[str], small: bool, method: str, dt: float, t_ns: int,
                    pending: list) -> None:
        """Tick robots robot by robot (``small``), else around one batched integration."""
        engines = self._engines
        if small:
            for name in names:  # TickEngine.tick up to its complete, which the fleet calls
                engine = engines[name]
                u_cmd, twist_clipped, timed_out = engine.decide(t_ns, dt)
                step, refusal = engine.simulator.step_or_hold(u_cmd, dt)
                pending.append((name, engine, step, refusal, twist_clipped, timed_out))
            return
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

    def _tick_rows(self, rows: Rows, method: str, dt: float, t_ns: int,
                   pending: list) -> RowsResult:
        """
        Tick a group's robots held in arrays (``core.rows``): every rule on their rows.

        The rules are the single robot's own functions, called on (B,) / (B, m) arrays: the
        hold's timeout (``simulator.hold_expiry``), the twist limits (``limits.limit_twist``),
        the mapping (``commands``), the input limits (``limits.limit_input``), the model's
        input domain, the integration (``batch_step``), the noise (``simulator.
        noise_increment``, each robot's own generator drawing its own row) and the heading
        wrap; the rows take the new state, input, counts and flags. Robots without a
        footprint, without odometry errors and with map -> odom the identity (``rows.
        eligible``). A robot whose command or step the core refuses finishes robot by robot
        through its engine (a view onto its row), as ``Simulator.step_or_hold`` does (the
        last applied input, else a hold).

        :returns: the rows' results (the refused robots' are in ``pending``).
        """
        names = rows.names
        cfg = rows.configure()
        model = rows.model
        mname = model.name
        m = model.n_inputs
        p = cfg.params
        x = rows.x
        u_prev = rows.u
        # --- decide: the hold and its timeout (TickEngine.decide, CommandHold.held) ---
        has = rows.has
        expired, timed_out = hold_expiry(t_ns * 1e-9 - rows.t_held, rows.timeout, rows.expired)
        rows.expired = np.where(has, expired, rows.expired)  # no command: nothing asked
        timed_out &= has
        rows.timeouts += timed_out & ~rows.timed_out
        rows.timed_out = timed_out.copy()
        values = np.where((has & ~timed_out)[:, None], rows.held, 0.0)
        as_input = (rows.kind == INPUT_KIND) & ~timed_out
        # A twist; or no command yet, or timed out: a zero twist (limited, then mapped).
        lin, ang = values[:, 0], values[:, 1]
        twist_clipped = np.zeros(len(names), dtype=bool)
        if cfg.bounds is not None:
            prev = None
            if cfg.accel:  # an acceleration bound: the applied twist
                if mname == 'bicycle':  # np.tan one robot at a time, as for one robot
                    prev = np.array([body_velocity_scalar(model, xi, ui, sp) for xi, ui, sp in
                                     zip(x.tolist(), u_prev.tolist(), cfg.sim_params)])
                    prev = (prev[:, 0], prev[:, 2])
                else:
                    v_prev, _, w_prev = body_velocity(model, x, u_prev, p)
                    prev = (v_prev, w_prev)
            has_rate = cfg.has_rate
            lin, ang, twist_clipped = limit_twist(
                lin, ang, None if prev is None else np.where(has_rate, prev[0], _NAN),
                None if prev is None else np.where(has_rate, prev[1], _NAN), dt, cfg.bounds)
        if mname == 'unicycle':
            mapped = np.stack((lin, ang), axis=1)
        elif mname == 'diff_drive':
            omega_l, omega_r = wheel_speeds(lin, ang, p)
            mapped = np.stack((omega_r, omega_l), axis=1) + np.zeros((len(names), 1))
        elif mname == 'bicycle':
            phi = np.where(cfg.angle, ang, yaw_rate_steering(lin, ang, p['wheelbase'],
                                                             u_prev[:, 1]))
            mapped = np.stack((lin, phi), axis=1)
        else:  # unicycle_dynamic
            mapped = np.stack((ang, speed_step_acceleration(lin, x[:, 3], dt)), axis=1)
        twist_clipped &= ~as_input
        u_cmd = np.where(as_input[:, None], values[:, :m], mapped)
        # --- prepare (Simulator.prepare_step): input limits, the model's domain ---
        ok = np.isfinite(u_cmd).all(axis=1)
        u = u_cmd
        clipped = np.zeros(len(names), dtype=bool)
        if cfg.any_limits:
            limited = limit_input(u_cmd, u_prev, cfg.lower, cfg.upper, cfg.rate, dt)
            u = np.where(cfg.limits_on[:, None], limited, u_cmd)
            clipped = (u != u_cmd).any(axis=1)
        for j, lo, hi in cfg.domain:
            ok &= (lo < u[:, j]) & (u[:, j] < hi)
        # --- integrate, check, noise, wrap (Simulator.finish_step) ---
        every = bool(ok.all())
        if every:
            x_new = batch_step(model, method, x, u, dt, p)
        else:
            x_new = np.full_like(x, _NAN)
            if ok.any():
                x_new[ok] = batch_step(model, method, x[ok], u[ok], dt,
                                       {k: v[ok] if isinstance(v, np.ndarray) else v
                                        for k, v in p.items()})
        finite = np.isfinite(x_new).all(axis=1)
        if len(cfg.noisy):
            noisy = cfg.noisy[finite[cfg.noisy]]  # a refused step draws nothing
            if len(noisy):
                x_new[noisy] = noise_increment(x_new[noisy], cfg.noise_std[noisy],
                                               math.sqrt(dt), rows.noise_draws(noisy))
                finite = np.isfinite(x_new).all(axis=1)
        hi_ = model.heading_index
        if hi_ is not None:
            theta = x_new[:, hi_]
            if ((theta > math.pi) | (theta <= -math.pi)).any():  # else wrap_angle keeps all
                x_new[:, hi_] = wrap_angle(theta)
        ok &= finite
        every = every and bool(finite.all())
        # --- commit (Simulator.finish_step, TickEngine.count_step) ---
        if mname == 'bicycle':  # np.tan one robot at a time, as TickEngine.complete does
            twist = np.array([body_velocity_scalar(model, xi, ui, sp) for xi, ui, sp in
                              zip(x_new.tolist(), u.tolist(), cfg.sim_params)],
                             dtype=float).reshape(-1, 3)
        else:
            twist = np.column_stack(body_velocity(model, x_new, u, p))
        clip = clipped | twist_clipped
        fresh = rows.fresh & ok
        limited, clipped_command = step_counts(clip & ok, rows.fresh)
        if every:
            rows.x = x_new.copy()
            rows.u = u.copy()
            rows.ticks += 1
            rows.time += dt
        else:
            rows.x = np.where(ok[:, None], x_new, x)
            rows.u = np.where(ok[:, None], u, u_prev)
            rows.ticks += ok
            rows.time = np.where(ok, rows.time + dt, rows.time)
        rows.limited += limited
        rows.clipped += clipped_command
        rows.fresh &= ~ok
        rows.steps += ok
        if not every:  # refused: robot by robot, with the refusal's own message
            engines, sims = rows.engines, rows.sims
            cmd_rows = u_cmd.tolist()
            for k in np.flatnonzero(~ok).tolist():
                s = sims[k]
                try:
                    s.prepare_step(cmd_rows[k], dt)
                    s._check_finite([_NAN], dt, u[k].tolist())
                except CoreError as exc:
                    step, refusal = s.hold_after_refusal(exc, dt)
                pending.append((names[k], engines[k], step, refusal, bool(twist_clipped[k]),
                                bool(timed_out[k])))
        return RowsResult(rows, x_new, u, twist, clip, timed_out, fresh)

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
