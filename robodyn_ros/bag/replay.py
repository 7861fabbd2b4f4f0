"""
Offline replay of a bag's command topic through the core, tick for tick as sim_node does.

No DDS and no wall clock: the tick times are the stamps of the recorded ``odom`` (the node's
tick times), so a replay differs from the node only where a command's arrival falls on the
other side of a tick. The loop only feeds the recorded commands, in receive order, to the
node's own per-robot engine (``core.engine.TickEngine``: hold, timeout, stale stamps, limits,
mapping, step) and ticks it on the recorded tick times. No rule or equation lives here.

Each compared tick steps the model by the recorded stamp difference, in sub-steps no longer
than the nominal period across a gap (``bag.spacing``); command receive times in another clock
than the odometry's stamps are detected and aligned, or refused (``bag.clocks``).

Command topics:

- ``cmd_vel`` (Twist or TwistStamped), or the bag's only Twist topic: each message takes
  effect at the first tick at or after its receive timestamp, and is judged at that tick's
  stamp t_k as the node does: a stamped command older than the timeout at t_k is dropped,
  else accepted at min(stamp, t_k); an unstamped one is accepted at t_k (its timeout runs
  from there); non-finite ones are rejected; the engine limits (``RobotSpec.twist_limits``)
  and maps the twist at every tick.
- ``cmd_input_applied`` (Float64MultiArray, one row per tick, layout ``core.applied``): the
  tick's stamp, the reset epoch and the model input the node applied at that tick; replaying
  it reproduces the recorded odometry to rounding. Bags from before that topic carry the
  same input in ``cmd_vel_applied`` (TwistStamped stamped with the tick time: u in
  ``angular.x, angular.y``, the epoch in ``linear.z``), replayed the same way; in a bag that
  has ``cmd_input_applied``, ``cmd_vel_applied`` is the applied body twist only, so asking for
  it replays ``cmd_input_applied`` (a note says so).
- ``wheel_speeds`` (Float64MultiArray ``[left, right]`` rad/s, diff_drive only), mapped on
  arrival.
- ``ackermann_cmd`` (ackermann_msgs/AckermannDriveStamped, bicycle with ``command_type:
  ackermann``): the input (v, phi) = (drive.speed, drive.steering_angle), judged by its stamp
  like a TwistStamped; a NaN or Inf in any field is rejected, as the node does.
- No command at all (``odometry_only``): the odometry's own body twist drives the model
  between its stamps, the consistency check of any recording with odometry.

The steps, each in its module: loading the recording (``bag.recording.load_recording``: topics,
decoding, clocks, stale commands), the engine at the start state (``bag.start``), the feed of
commands in receive order (``bag.feed``), then here the tick times and the loop; the
comparison with the recording is ``bag.compare``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
import math
from typing import Any

import numpy as np

from robodyn_ros.bag.errors import ReplayError
from robodyn_ros.bag.feed import Feed
from robodyn_ros.bag.recording import Recording
from robodyn_ros.bag.spacing import Spacing, substep_times
from robodyn_ros.bag.start import engine_at_start, from_first_input
from robodyn_ros.core import CoreError, EngineRun, get_model, RobotSpec, RunError, \
    tick_period_ns, TickEngine

PROGRESS_STEP = 5000
"""Ticks between two calls of replay's progress callback."""


@dataclass
class ReplayResult:
    """Replayed trajectory on the recorded tick times, beside what was recorded."""

    spec: RobotSpec
    recording: Recording
    start: str  # 'bag' or 'config'
    dt: float  # [s] nominal tick period
    t_ns: np.ndarray  # (N,) tick times compared
    recorded_pose: np.ndarray  # (N, 3)
    recorded_twist: np.ndarray  # (N, 2)
    state: np.ndarray  # (N, n) replayed state after each tick (the odometry's, as on odom)
    u_applied: np.ndarray  # (N, m)
    twist: np.ndarray  # (N, 2) replayed body (v_x, omega_z)
    timeouts: int = 0  # times the held command timed out (events, as the node counts them)
    resets: int = 0  # ~/reset re-anchorings seen in the cmd_vel_applied epoch
    noise_skip: int = 0  # node ticks before the first recorded one (noise stream alignment)
    change: np.ndarray | None = None  # (N, 2) sum of step * |dv|, step * |dw| into each tick
    spacing: Spacing | None = None
    applied_commands: int = 0  # commands the engine accepted (stale ones at their tick not)
    timed_out_ticks: int = 0
    truth: np.ndarray | None = None  # (N, n) replayed true state (map frame: scans, collisions)
    collisions: int = 0  # steps not taken: the footprint into the map or another robot's

    def events_line(self) -> str:
        """Return one line counting the replay's timeouts, resets and aligned noise draws."""
        return (f'replay events: {self.timeouts} command timeout(s), {self.resets} reset(s) '
                f'followed, {self.noise_skip} noise draw(s) skipped to align with the '
                f'recording; {self.timed_out_ticks} step(s) ran timed out')

    def collisions_line(self) -> str | None:
        """Return one line counting the steps a footprint did not take; None without one."""
        if not self.spec.footprint_radius > 0.0:
            return None
        return (f'collisions: {self.collisions} step(s) not taken (the footprint would have '
                'hit the map or another robot), as the node counts them')

    @property
    def t(self) -> np.ndarray:
        """Tick times [s] relative to the first compared tick."""
        return (self.t_ns - self.t_ns[0]) * 1e-9 if len(self.t_ns) else np.zeros(0)

    @property
    def pose(self) -> np.ndarray:
        """Replayed (x, y, yaw), shape (N, 3)."""
        hi = get_model(self.spec.model).heading_index
        yaw = self.state[:, hi] if hi is not None else np.zeros(len(self.state))
        return np.column_stack([self.state[:, 0], self.state[:, 1], yaw])


def _check(rec: Recording, spec: RobotSpec, start: str) -> tuple[str, Any]:
    """Return the start ('bag' or 'config') and the model, or refuse what cannot replay."""
    if start == 'auto':
        start = 'bag'
    if start not in ('bag', 'config'):
        raise ReplayError(f'unknown start {start!r}; expected auto, bag or config')
    try:
        model = get_model(spec.model)
    except (CoreError, ValueError) as err:
        raise ReplayError(f'parameter model: {err}') from None
    if rec.command_kind == 'wheels' and model.name != 'diff_drive':
        raise ReplayError(f'{rec.command_topic} holds wheel speeds, which drive only model '
                          f'diff_drive, not {model.name}')
    if rec.command_kind == 'ackermann' and model.name != 'bicycle':
        raise ReplayError(f'{rec.command_topic} holds Ackermann commands, which drive only '
                          f'model bicycle, not {model.name}')
    if not spec.publish_rate > 0.0:
        raise ReplayError(f'publish_rate must be > 0 Hz, got {spec.publish_rate}')
    if len(rec.odom_ns) == 0:  # no recorded odometry: tick at the node's rate from a command
        if len(rec.command_ns) == 0:
            raise ReplayError(f'{rec.command_topic} holds no usable command and the bag no '
                              'odometry: nothing to replay')
        start = 'config'
    if start == 'bag' and len(rec.odom_ns) < 2:
        raise ReplayError(f'{rec.odom_topic} holds {len(rec.odom_ns)} message(s); a replay '
                          'from the bag needs at least two')
    return start, model


def _tick_times(rec: Recording, spec: RobotSpec, start: str) -> tuple[np.ndarray, int]:
    """Return the compared tick times and the time the first interval starts from."""
    period_ns = tick_period_ns(spec.publish_rate)
    if len(rec.odom_ns) == 0:  # from the first command until the timeout after the last
        tail = spec.cmd_vel_timeout if spec.cmd_vel_timeout > 0.0 else 1.0  # [s]
        count = int((rec.command_ns[-1] - rec.command_ns[0]) // period_ns) \
            + int(math.ceil(tail / spec.dt)) + 1
        first = int(rec.command_ns[0])
        return first + period_ns * np.arange(1, count + 1, dtype=np.int64), first
    if start == 'bag':
        return rec.odom_ns[1:], int(rec.odom_ns[0])
    return rec.odom_ns, int(rec.odom_ns[0]) - period_ns  # the node's first tick: one period


@dataclass
class Begun:
    """
    A replay's first steps taken (``begin``): the recording checked, the engine at its start.

    ``bag.replay.replay`` and ``bag.fleet_replay`` (each robot) start the same way and build
    their results the same way (``result``); only the loop between differs.
    """

    rec: Recording  # from its first recorded input when it starts from the bag
    spec: RobotSpec
    start: str  # 'bag' or 'config'
    model: Any
    engine: TickEngine
    noise_skip: int
    feed: Feed
    ticks: np.ndarray  # (N,) int64 compared tick times
    previous: int  # [ns] the time the first interval starts from
    last: tuple[float, float]  # the body twist (v_x, omega_z) before the first step

    @property
    def intervals(self) -> np.ndarray:
        """Return the interval [ns] into each compared tick (the first from ``previous``)."""
        ticks = np.asarray(self.ticks, dtype=np.int64)
        if not len(ticks):
            return np.zeros(0, dtype=np.int64)
        return ticks - np.concatenate([[self.previous], ticks[:-1]]).astype(np.int64)

    def result(self, period_ns: int, rows: Any, label: str = '') -> ReplayResult:
        """
        Return the ``ReplayResult`` of the replay's rows, one per compared tick.

        :param rows: what the loop kept (``_Loop``, a fleet replay's robot): ``states``,
            ``truth``, ``inputs``, ``twist`` and ``change``, each a list (or an array) of one
            row per compared tick, and its ``steps`` and ``timed_out_ticks``.
        :param label: put before the error message (``robot tb0: ``).
        :raises ReplayError: the bag's commands exist but the engine applied none.
        """
        rec, spec, engine, model = self.rec, self.spec, self.engine, self.model
        applied = engine.counts.accepted
        if applied == 0 and len(rec.command_ns) and rec.command_kind != 'odometry':
            ticks = self.ticks
            raise ReplayError(
                f'{label}none of the {len(rec.command_ns)} commands on {rec.command_topic} was '
                f'applied (received {rec.command_ns[0] * 1e-9:.9g}..'
                f'{rec.command_ns[-1] * 1e-9:.9g} s, ticks at {ticks[0] * 1e-9:.9g}..'
                f'{ticks[-1] * 1e-9:.9g} s); nothing was replayed')
        first = 1 if self.start == 'bag' else 0
        return ReplayResult(
            spec=spec, recording=rec, start=self.start, dt=spec.dt,
            t_ns=np.asarray(self.ticks, dtype=np.int64), recorded_pose=rec.odom_pose[first:],
            recorded_twist=rec.odom_twist[first:],
            state=_rows(rows.states, model.n_states),
            u_applied=_rows(rows.inputs, model.n_inputs), twist=_rows(rows.twist, 2),
            timeouts=engine.counts.timeouts, resets=self.feed.resets,
            noise_skip=self.noise_skip, change=_rows(rows.change, 2),
            spacing=Spacing.of(self.intervals, period_ns, rows.steps), applied_commands=applied,
            timed_out_ticks=rows.timed_out_ticks, truth=_rows(rows.truth, model.n_states),
            collisions=engine.counts.collisions)


def begin(rec: Recording, spec: RobotSpec, start: str, max_skip: int,
          grid: Any = None) -> Begun:
    """
    Check the recording, put the engine at the start state, find the tick times, start the feed.

    :raises ReplayError: the recording cannot replay with this spec (``_check``), or the
        engine cannot start (``bag.start``).
    """
    start, model = _check(rec, spec, start)
    if start == 'bag':
        rec = from_first_input(rec)
    engine, noise_skip = engine_at_start(rec, spec, model, start, max_skip)
    engine.set_grid(grid)
    ticks, previous = _tick_times(rec, spec, start)
    feed = Feed(rec, engine, spec.dt)
    if start == 'bag':  # commands up to the first recorded tick are already in the hold
        feed.before_start(int(rec.odom_ns[0]))
    last = rec.odom_twist[0] if start == 'bag' else (0.0, 0.0)
    return Begun(rec, spec, start, model, engine, noise_skip, feed, ticks, previous,
                 (float(last[0]), float(last[1])))


def replay(rec: Recording, spec: RobotSpec, *, start: str = 'auto',
           progress: Callable[[int, int], None] | None = None,
           max_skip: int = 200_000, grid: Any = None) -> ReplayResult:
    """
    Step the core through the recorded ticks under the recorded commands.

    Named steps: check, the engine at the start state, the tick times (``begin``), the loop
    (commands fed up to each step's time, sub-steps by ``bag.spacing``), the result
    (``Begun.result``).

    :param rec: The decoded recording.
    :param spec: Model, limits, noise, timeout and rate from the node's parameters.
    :param start: ``'bag'``: start from the first recorded odometry (pose, and speed for
        unicycle_dynamic) and compare from the second tick on; ``'config'``: start from the
        configured initial pose with a fresh noise generator, the first recorded odometry
        being the node's first tick; ``'auto'``: ``'bag'``. With process noise, ``'bag'``
        first finds how many ticks the node had made before the first recorded one (by
        matching that tick's ``cmd_vel_applied`` step against the seeded noise stream, up to
        ``max_skip`` ticks), so a recording started mid-run still replays exactly.
    :param progress: Called as ``progress(done, total)`` every ``PROGRESS_STEP`` ticks and
        once with ``done == total`` at the end.
    :param grid: the map (a ``core.world.OccupancyGrid``) the node ran in: with the spec's
        ``footprint_radius`` its collisions are replayed (None: no map).
    :raises ReplayError: the spec does not build a Simulator, a command does not map, or the
        bag's commands exist but none was applied.
    """
    begun = begin(rec, spec, start, max_skip, grid)
    period_ns = tick_period_ns(spec.publish_rate)
    loop = _loop(begun, period_ns, progress)
    n_ticks = len(begun.ticks)
    if progress is not None:
        progress(n_ticks, n_ticks)
    return begun.result(period_ns, loop)


@dataclass
class _Loop:
    """What the loop kept of each compared tick, one row each."""

    states: np.ndarray
    truth: np.ndarray
    inputs: np.ndarray
    twist: np.ndarray
    change: np.ndarray
    steps: int
    timed_out_ticks: int


def _rows(rows: list, width: int) -> np.ndarray:
    return np.array(rows, dtype=float).reshape(len(rows), width)


def _steps(t_list: list[int], intervals: list[int], period_ns: int,
           nominal: float) -> tuple[list[int], list[float], np.ndarray]:
    """
    Return the steps of the compared ticks: their times, lengths, and how many each tick has.

    A tick on the node's grid is one step of the nominal dt; another interval is stepped in
    ``bag.spacing``'s sub-steps (none for a repeated stamp: its commands are only taken).
    """
    if all(interval == period_ns for interval in intervals):
        return t_list, [nominal] * len(t_list), np.ones(len(t_list), dtype=np.int64)
    times: list[int] = []
    dts: list[float] = []
    counts = []
    for t_ns, interval in zip(t_list, intervals):
        if interval == period_ns:  # one step of exactly the node's dt
            times.append(t_ns)
            dts.append(nominal)
            counts.append(1)
            continue
        sub, dt = substep_times(t_ns, interval, period_ns, nominal)
        times.extend(sub)
        dts.extend([dt] * len(sub))
        counts.append(len(sub))
    return times, dts, np.array(counts, dtype=np.int64)


def _loop(begun: Begun, period_ns: int, progress: Callable[[int, int], None] | None) -> _Loop:
    """
    Tick the engine through the compared ticks: the commands fed up to each step's time.

    Each interval is stepped in ``bag.spacing``'s sub-steps (one step of the nominal dt on the
    node's grid, the common case); the engine runs the steps in one call (``TickEngine.run``,
    bit for bit its ``advance`` step by step), cut only where a repeated stamp takes its
    commands without a step and where progress is reported. Per compared tick it keeps the
    odometry's state, the applied input and body twist (v_x, omega_z) at its end and the sum
    of step * |change| of that twist into it (the quantisation bound's input).

    :raises ReplayError: a step failed (the message names its time).
    """
    engine, feed = begun.engine, begun.feed
    t_list = begun.ticks.tolist()
    first = (engine.odom_state, engine.u_applied, engine.state)  # before the first step
    times, dts, counts = _steps(t_list, begun.intervals.tolist(), period_ns, begun.spec.dt)
    ends = np.cumsum(counts)  # steps taken once each tick is done
    n_ticks = len(t_list)
    # Where the run is cut: a repeated stamp (its commands taken at its time), a progress call.
    cuts = sorted(set(np.flatnonzero(counts == 0).tolist()) | set(
        range(PROGRESS_STEP - 1, n_ticks - 1, PROGRESS_STEP) if progress is not None else ()))
    runs = []
    done = 0
    t_ns = begun.previous
    try:
        for k in cuts + [n_ticks - 1]:
            end = int(ends[k]) if n_ticks else 0
            if end > done:
                runs.append(engine.run(times[done:end], dts[done:end], feed.until,
                                       feed.next_ns))
                done = end
            if not n_ticks:
                break
            t_ns = t_list[k]
            if counts[k] == 0:
                feed.until(t_ns)  # a repeated stamp: no step, its commands taken
            if progress is not None and (k + 1) % PROGRESS_STEP == 0 and k + 1 < n_ticks:
                progress(k + 1, n_ticks)  # the last tick's call follows the loop, once
    except RunError as err:
        raise ReplayError(f'tick at t={err.t_ns * 1e-9:.9f} s: {err}') from None
    except CoreError as err:
        raise ReplayError(f'tick at t={t_ns * 1e-9:.9f} s: {err}') from None
    return _per_tick(runs, first, counts, ends, dts, begun.last)


def _per_tick(runs: list[EngineRun], first: tuple, counts: np.ndarray, ends: np.ndarray,
              dts: list[float], last: tuple[float, float]) -> _Loop:
    """Return the rows of each compared tick: its last step's (or the ones before it)."""
    n, m = len(first[0]), len(first[1])
    odom = np.vstack([np.reshape(first[0], (1, n))] + [run.odom for run in runs])
    truth = np.vstack([np.reshape(first[2], (1, n))] + [run.state for run in runs])
    inputs = np.vstack([np.reshape(first[1], (1, m))] + [run.u_applied for run in runs])
    twist = np.vstack([[[last[0], 0.0, last[1]]]] + [run.odom_twist for run in runs])[:, ::2]
    timed_out = sum(int(run.timed_out.sum()) for run in runs)
    index = ends  # row of each tick's last step (row 0: none yet)
    # step * |change| of the twist into each step, summed over each tick's steps in order
    step_change = np.abs(np.diff(twist, axis=0)) * np.reshape(np.asarray(dts, dtype=float),
                                                              (-1, 1))
    change = np.zeros((len(counts), 2))
    one = counts == 1
    change[one] = step_change[index[one] - 1]
    for k in np.flatnonzero(counts > 1).tolist():
        cv = cw = 0.0
        for dv, dw in step_change[index[k] - counts[k]:index[k]].tolist():
            cv += dv
            cw += dw
        change[k] = (cv, cw)
    return _Loop(odom[index], truth[index], inputs[index], twist[index], change,
                 int(ends[-1]) if len(ends) else 0, timed_out)
