"""
A fleet of robots ticked together: one batched integration per (model, method) group.

``FleetEngine`` owns one ``TickEngine`` per named robot and ticks them all at one stamp. Every
rule of a tick stays per robot, in the robot's own engine and Simulator (``TickEngine.decide``:
hold, timeout, stale stamps, twist limits and mapping; ``Simulator.prepare_step``: command
checks, input limits, the model's input domain; ``Simulator.finish_step``: finiteness, the
robot's own seeded noise draw, heading wrap), so each robot's limits, timeout, noise and seed
are its own. Only the integration is shared: the robots of a group (same model, method and
dt) are advanced by ONE core call on a (B, n) state with (B, m) inputs, per-robot model
parameters as (B,) arrays.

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

from .engine import RobotSpec, TickEngine, TickResult
from .errors import CoreError
from .integrators import _advance
from .models import arc_displacement, Model
from .world import gate_steps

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
    :raises CoreError: a spec does not build a TickEngine, or its model is time-varying.
    """

    MIN_BATCH = 4

    def __init__(self, specs: Mapping[str, RobotSpec] | None = None, *,
                 min_batch: int = MIN_BATCH) -> None:
        self._engines: dict[str, TickEngine] = {}
        self.min_batch = int(min_batch)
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
        engine = TickEngine(spec, x0=x0)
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

    def tick(self, t_ns: int) -> dict[str, TickResult]:
        """
        Tick every robot at ``t_ns`` [ns]: one batched integration per group.

        :returns: robot name -> its TickResult, in the fleet's order.
        """
        results: dict[str, TickResult] = {}
        pending: list = []  # (name, engine, step, refusal, twist_clipped, timed_out)
        for (_, method, dt), names in self.groups():
            self._tick_group(names, method, dt, t_ns, results, pending)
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
                u_cmd, twist_clipped, timed_out = engine.decide(t_ns)
                step, refusal = engine.simulator.step_or_hold(u_cmd, dt)
                pending.append((name, engine, step, refusal, twist_clipped, timed_out))
            return
        prepared = []  # (name, engine, u, clipped, twist_clipped, timed_out)
        states = []
        inputs = []
        for name in names:
            engine = engines[name]
            u_cmd, twist_clipped, timed_out = engine.decide(t_ns)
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
    def _params(model: Model, engines: list[TickEngine]) -> dict:
        """Return the group's parameters: a float where all robots agree, else a (B,) array."""
        params = [engine.simulator.params for engine in engines]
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
