"""
A fleet group's robots held in arrays: each robot's engine a view onto its row.

``core.fleet`` ticks a group of robots (same model, method and step) with every rule on
arrays, one row per robot. So that a tick is array operations with no per-robot Python, the
robots' per-tick state lives in the group's arrays (``Rows``) while the fleet holds them:
the state and applied input, the tick count, simulated time and the block of noise draws
being served (``Simulator``; ``Simulator.noise_block`` draws the next block from the robot's
own generator, ``Rows.noise_draws`` serves a step of every noisy robot at once), the held
command, its stamp, expiry and timeout (``CommandHold``), and the engine's command kind,
fresh and timed-out flags, reset epoch and the counts a tick adds (``TickEngine``).

A bound robot's ``TickEngine``, ``Simulator`` and ``CommandHold`` are the same objects, of a
subclass (``RowEngine``, ``RowSimulator``, ``RowHold``) whose fields above are properties
reading and writing the robot's row. Everything else about them is unchanged: every method a
caller (the node's intake, a reset, the diagnostics, the fleet's robot-by-robot fallback for
a refused step) uses runs the single robot's own code on its row; there is no second copy of
a rule. The per-robot parameters the rules read (model parameters, limits, twist limits,
steering input, noise) are gathered into arrays once (``Rows.config``) and again after a
robot's ``reconfigure`` or ``set_*``. The counts a tick adds (steps, limited ticks, clipped
commands, timeouts) are kept per row and folded into the robot's ``EngineCounts`` when it is
read (``engine.counts``), so ``vars(engine.counts)`` is what the robot alone would count.

``bind`` takes a plain engine into a row (its values moved into the arrays), ``unbind`` gives
them back (a robot removed from the fleet, or one that leaves the array path: a footprint, a
moved map -> odom, a change of method, a held command of another length; a robot with odometry
errors never takes a row). A new ``Rows`` of a
group (robots added or removed) takes the rows of robots bound elsewhere array to array.
Not thread-safe, like the engine.
"""

from __future__ import annotations

import math

import numpy as np

from .engine import _INPUT, _TWIST, EngineCounts, TickEngine, TickResult
from .simulator import CommandHold, NOISE_BLOCK, Simulator

_NAN = math.nan
_NO_TWIST_LIMITS = (_NAN,) * 6
_IDENTITY = (0.0, 0.0, 0.0)
#: A held command's kind as a code (the engine's ``_kind``: None, a twist or a model input).
_KINDS = (None, _TWIST, _INPUT)
_KIND_CODES = {kind: code for code, kind in enumerate(_KINDS)}
INPUT_KIND = _KIND_CODES[_INPUT]
#: Width of a held command in a row (a twist, or a model input of the row models).
HELD_WIDTH = 2

__all__ = ['Rows', 'RowsResult', 'bind', 'unbind', 'bound']


def _field(array: str) -> property:
    """Return a property of a bound object: its row of the group's array ``array``."""
    def get(obj):  # a list of floats for a row of a 2-d array, else a Python scalar
        values = getattr(obj._rows, array)
        return values[obj._k].tolist() if values.ndim == 2 else values.item(obj._k)

    def set_(obj, value):
        getattr(obj._rows, array)[obj._k] = value

    return property(get, set_, doc=f"The robot's row of ``Rows.{array}``.")


class RowSimulator(Simulator):
    """A bound robot's Simulator: state, applied input, tick count and time in its row."""

    _x = _field('x')
    _u = _field('u')
    ticks = _field('ticks')
    time = _field('time')
    _FIELDS = ('_x', '_u', 'ticks', 'time', '_draws')

    @property
    def _draws(self) -> list:
        """Return the noise stream's next draws, last first (``Simulator.noise_draw``)."""
        rows, k = self._rows, self._k
        return rows.draws[k, rows.cursor.item(k):][::-1].tolist()

    @_draws.setter
    def _draws(self, draws: list) -> None:
        rows, k = self._rows, self._k
        left = len(draws)
        rows.cursor[k] = NOISE_BLOCK - left
        if left:
            rows.draws[k, NOISE_BLOCK - left:] = draws[::-1]

    def noise_draw(self) -> list:
        """Return the next step's draw (``Simulator.noise_draw``), served from the row."""
        rows, k = self._rows, self._k
        return rows.noise_draws(np.array([k]))[0].tolist()

    @property
    def state_list(self) -> list:
        """Return the state as a new list of floats (its row's)."""
        return self._rows.x[self._k].tolist()

    @property
    def u_applied_list(self) -> list:
        """Return the last applied input as a new list of floats (its row's)."""
        return self._rows.u[self._k].tolist()

    def set_params(self, params) -> None:
        """Update the parameters (``Simulator.set_params``); the group gathers them again."""
        super().set_params(params)
        self._rows.config = None

    def set_limits(self, limits) -> None:
        """Replace the input limits (``Simulator.set_limits``); gathered again."""
        super().set_limits(limits)
        self._rows.config = None

    def set_noise_std(self, std) -> None:
        """Replace the noise std (``Simulator.set_noise_std``); gathered again."""
        super().set_noise_std(std)
        self._rows.config = None

    def set_method(self, method) -> None:
        """Change the method (``Simulator.set_method``): the robot leaves its group's rows."""
        engine = self._rows.engines[self._k]
        eject(engine)
        self.set_method(method)


class RowHold(CommandHold):
    """A bound robot's CommandHold: the held command, its stamp, expiry and timeout in a row."""

    _expired_after = _field('expired')
    timeout = _field('timeout')
    _FIELDS = ('_u', '_t', '_expired_after', 'timeout')

    @property
    def _u(self):
        """Return the held command, a tuple of floats, or None."""
        rows, k = self._rows, self._k
        return tuple(rows.held[k].tolist()) if rows.has.item(k) else None

    @_u.setter
    def _u(self, value) -> None:
        rows, k = self._rows, self._k
        if value is None:
            rows.has[k] = False
        elif len(value) == HELD_WIDTH:
            rows.held[k] = value
            rows.has[k] = True
        else:  # a command of another length (the core refuses it): robot by robot
            eject(rows.engines[k])
            self._u = value

    def take(self, u: tuple, t: float) -> None:
        """Hold ``u`` from time t [s] (``CommandHold.take``, written into the row)."""
        rows, k = self._rows, self._k
        if len(u) != HELD_WIDTH:
            self._u = u  # robot by robot from now on
            self.take(u, t)
            return
        rows.held[k, 0], rows.held[k, 1] = u
        rows.has[k] = True
        rows.t_held[k] = t
        rows.expired[k] = _NAN

    @property
    def _t(self):
        """Return the time [s] the held command was accepted, or None."""
        rows, k = self._rows, self._k
        return rows.t_held.item(k) if rows.has.item(k) else None

    @_t.setter
    def _t(self, value) -> None:
        self._rows.t_held[self._k] = 0.0 if value is None else value


class RowEngine(TickEngine):
    """A bound robot's TickEngine: its command kind, flags, epoch and new counts in its row."""

    _fresh = _field('fresh')
    _timed_out = _field('timed_out')
    epoch = _field('epoch')
    _FIELDS = ('_kind', '_fresh', '_timed_out', 'epoch')

    @property
    def _kind(self):
        """Return the held command's kind (None, twist or input)."""
        return _KINDS[self._rows.kind.item(self._k)]

    @_kind.setter
    def _kind(self, value) -> None:
        self._rows.kind[self._k] = _KIND_CODES[value]

    @property
    def counts(self) -> EngineCounts:
        """
        Return the robot's EngineCounts, the counts its row added folded in.

        The engine's own code counts into ``_counts`` directly (what it counts is added to
        the row's: the sum is the same).
        """
        rows, k, counts = self._rows, self._k, self._counts
        for name, array in (('steps', rows.steps), ('limited_ticks', rows.limited),
                            ('clipped', rows.clipped), ('timeouts', rows.timeouts)):
            added = array.item(k)
            if added:
                setattr(counts, name, getattr(counts, name) + int(added))
                array[k] = 0
        return counts

    @counts.setter
    def counts(self, value: EngineCounts) -> None:
        rows, k = self._rows, self._k
        for array in (rows.steps, rows.limited, rows.clipped, rows.timeouts):
            array[k] = 0
        self._counts = value

    def _take(self, kind: str, values: tuple[float, ...], t: float) -> None:
        """Hold an accepted command (``TickEngine._take``), written into the row at once."""
        if len(values) != HELD_WIDTH:
            super()._take(kind, values, t)  # the hold takes the robot off its row
            return
        rows, k = self._rows, self._k
        rows.held[k, 0], rows.held[k, 1] = values
        rows.has[k] = True
        rows.t_held[k] = t
        rows.expired[k] = _NAN
        rows.kind[k] = _KIND_CODES[kind]
        rows.fresh[k] = True

    def reconfigure(self, spec) -> None:
        """Take a live change (``TickEngine.reconfigure``); gathered again, or unbound."""
        rows = self._rows
        super().reconfigure(spec)
        rows.config = None
        if self._radius > 0.0:  # a footprint: robot by robot (gated against the others)
            eject(self)

    def place_in_map(self, x: float, y: float, yaw: float) -> list[float]:
        """Put the robot in the map (``TickEngine.place_in_map``); unbound if map -> odom moved."""
        state = super().place_in_map(x, y, yaw)
        if self._odometry.map_to_odom != _IDENTITY:
            eject(self)
        return state


_PLAIN = {RowEngine: TickEngine, RowSimulator: Simulator, RowHold: CommandHold}


def bound(engine: TickEngine) -> bool:
    """Whether the engine is a view onto a group's row."""
    return type(engine) is RowEngine


def eligible(engine: TickEngine) -> bool:
    """
    Whether the robot can tick on arrays (take a row).

    No footprint, no odometry errors, map -> odom the identity, a row model, and no held
    command of another length than a row's.
    """
    odometry = engine._odometry
    held = engine._hold._u
    return engine._radius == 0.0 and odometry._sim is None and \
        odometry.map_to_odom == _IDENTITY and engine._model.name in ROW_MODELS and \
        (held is None or len(held) == HELD_WIDTH)


#: Models whose per-robot rules the fleet evaluates on arrays (the others robot by robot).
ROW_MODELS = ('unicycle', 'diff_drive', 'bicycle', 'unicycle_dynamic')


def _parts(engine: TickEngine) -> tuple:
    return (engine, engine._sim, engine._hold)


def bind(engine: TickEngine, rows: Rows, k: int) -> None:
    """Move a plain engine's per-tick values into row ``k`` of ``rows``; it becomes a view."""
    engine._before = None  # no footprint: nothing to put back after a step
    for obj, cls in zip(_parts(engine), (RowEngine, RowSimulator, RowHold)):
        values = [obj.__dict__.pop(name) for name in cls._FIELDS]
        obj._rows, obj._k = rows, k
        obj.__class__ = cls
        for name, value in zip(cls._FIELDS, values):
            setattr(obj, name, value)


def unbind(engine: TickEngine) -> None:
    """Give a view's values back to its plain engine (which no longer reads its row)."""
    engine.counts  # the row's counts folded in
    for obj in _parts(engine):
        cls = type(obj)
        values = [getattr(obj, name) for name in cls._FIELDS]
        obj.__class__ = _PLAIN[cls]
        del obj._rows, obj._k
        obj.__dict__.update(zip(cls._FIELDS, values))


def eject(engine: TickEngine) -> None:
    """Take a bound robot off its row now; its fleet lays its groups out again next tick."""
    rows = engine._rows
    unbind(engine)
    rows.fleet._groups = None


class _Config:
    """A group's per-robot parameters as arrays (what the rules read besides the state)."""

    def __init__(self, rows: Rows, params: dict) -> None:
        engines, sims = rows.engines, rows.sims
        self.params = params
        self.sim_params = [s._params for s in sims]  # read only
        bounds = [e._twist_limits.bounds if e._twist_limits is not None else _NO_TWIST_LIMITS
                  for e in engines]
        self.bounds = None
        self.accel = False
        if any(b is not _NO_TWIST_LIMITS for b in bounds):
            self.bounds = np.array(bounds, dtype=float).T
            self.has_rate = np.array([e._twist_limits is not None and e._twist_limits.has_rate
                                      for e in engines])
            self.accel = bool(self.has_rate.any())
        self.angle = np.array([e._steering == 'angle' for e in engines])
        self.limits_on = np.array([s._limits_on for s in sims])
        self.any_limits = bool(self.limits_on.any())
        if self.any_limits:
            self.lower = np.array([s.limits.lower for s in sims])
            self.upper = np.array([s.limits.upper for s in sims])
            self.rate = np.array([s.limits.rate for s in sims])
        self.noisy = np.array([k for k, s in enumerate(sims) if s._noise_on], dtype=np.intp)
        self.noise_std = np.array([s.noise_std for s in sims])
        self.domain = sims[0]._domain


class Rows:
    """
    One group's robots in arrays, row k the robot ``names[k]`` (see the module docstring).

    :param fleet: the FleetEngine (an ejected robot makes it lay its groups out again).
    :param positions: each robot's place in the fleet's order (``FleetTick``'s arrays).
    :param params: ``params(engines)``: the group's model parameters (``FleetEngine._params``).
    """

    ARRAYS = ('x', 'u', 'ticks', 'time', 'held', 'has', 't_held', 'expired', 'timeout', 'kind',
              'fresh', 'timed_out', 'epoch', 'steps', 'limited', 'clipped', 'timeouts',
              'draws', 'cursor')

    def __init__(self, fleet, names: list[str], engines: list[TickEngine], positions: list[int],
                 params) -> None:
        b = len(engines)
        model = engines[0].model
        self.fleet = fleet
        self.model = model
        self.names = names
        self.engines = engines
        self.sims = [e._sim for e in engines]
        self.index = {name: k for k, name in enumerate(names)}
        self.positions = np.array(positions, dtype=np.intp)
        self._params = params
        self.config: _Config | None = None
        self.x = np.zeros((b, model.n_states))
        self.u = np.zeros((b, model.n_inputs))
        self.ticks = np.zeros(b, dtype=np.int64)
        self.time = np.zeros(b)
        self.held = np.zeros((b, HELD_WIDTH))
        self.has = np.zeros(b, dtype=bool)
        self.t_held = np.zeros(b)
        self.expired = np.full(b, _NAN)
        self.timeout = np.zeros(b)
        self.kind = np.zeros(b, dtype=np.int8)
        self.fresh = np.zeros(b, dtype=bool)
        self.timed_out = np.zeros(b, dtype=bool)
        self.epoch = np.zeros(b, dtype=np.int64)
        self.steps = np.zeros(b, dtype=np.int64)  # counts added since last folded
        self.limited = np.zeros(b, dtype=np.int64)
        self.clipped = np.zeros(b, dtype=np.int64)
        self.timeouts = np.zeros(b, dtype=np.int64)
        # Each robot's noise stream: its block of draws and the next one (Simulator._draws).
        self.draws = np.zeros((b, NOISE_BLOCK, model.n_states))
        self.cursor = np.full(b, NOISE_BLOCK, dtype=np.intp)
        moved: dict[int, tuple[Rows, list[int], list[int]]] = {}  # rows bound elsewhere
        for k, engine in enumerate(engines):
            if bound(engine):
                entry = moved.setdefault(id(engine._rows), (engine._rows, [], []))
                entry[1].append(k)
                entry[2].append(engine._k)
            else:
                bind(engine, self, k)
        for old, new_k, old_k in moved.values():
            for name in self.ARRAYS:
                getattr(self, name)[new_k] = getattr(old, name)[old_k]
            for k in new_k:
                for obj in _parts(engines[k]):
                    obj._rows, obj._k = self, k

    def configure(self) -> _Config:
        """Return the per-robot parameters as arrays (gathered again after a change)."""
        if self.config is None:
            self.config = _Config(self, self._params(self.model, self.engines))
        return self.config

    def noise_draws(self, index: np.ndarray) -> np.ndarray:
        """
        Return the next step's noise draw of the robots ``index`` (K, n), one row each.

        Each robot's own stream, as ``Simulator.noise_draw`` serves it: a block of
        ``NOISE_BLOCK`` steps from its generator (``Simulator.noise_block``), a step at a time.
        """
        cursor = self.cursor[index]
        empty = cursor == NOISE_BLOCK
        if empty.any():
            for k in index[empty].tolist():
                self.draws[k] = self.sims[k].noise_block()
            cursor[empty] = 0
        self.cursor[index] = cursor + 1
        return self.draws[index, cursor]

    def release(self) -> None:
        """Unbind the robots still bound to these rows (a new layout did not take them)."""
        for engine in self.engines:
            if bound(engine) and engine._rows is self:
                unbind(engine)


class RowsResult:
    """One tick of a group's rows: arrays, one row per robot (``FleetTick``)."""

    __slots__ = ('index', 'positions', 'state', 'u', 'twist', 'clipped', 'timed_out', 'fresh',
                 'epoch')

    def __init__(self, rows: Rows, state: np.ndarray, u: np.ndarray, twist: np.ndarray,
                 clipped: np.ndarray, timed_out: np.ndarray, fresh: np.ndarray) -> None:
        """Keep the tick's arrays (none of them is changed afterwards)."""
        self.index = rows.index
        self.positions = rows.positions
        self.state = state
        self.u = u
        self.twist = twist
        self.clipped = clipped
        self.timed_out = timed_out
        self.fresh = fresh
        self.epoch = rows.epoch.copy()

    #: TickResult field -> this result's array (odometry = truth on the array path).
    ARRAYS = {'state': 'state', 'odom': 'state', 'u_applied': 'u', 'twist': 'twist',
              'odom_twist': 'twist', 'clipped': 'clipped', 'timed_out': 'timed_out',
              'fresh': 'fresh', 'epoch': 'epoch'}

    def array(self, field: str) -> np.ndarray:
        """Return the array of a TickResult field, one row per robot."""
        return getattr(self, self.ARRAYS[field])

    def result(self, k: int) -> TickResult:
        """Return row k as the TickResult the robot alone would have given."""
        state = self.state[k].tolist()
        twist = tuple(self.twist[k].tolist())
        return TickResult(state, self.u[k].tolist(), twist, self.clipped.item(k),
                          self.timed_out.item(k), None, self.fresh.item(k), self.epoch.item(k),
                          list(state), twist, False, _IDENTITY)
