"""
A fleet bag's robots replayed together: one ``core.fleet.FleetEngine``, as in the fleet node.

Robots with a footprint stop each other in the fleet node: after each tick's step,
``FleetEngine.tick`` gates every footprint against the others (``core.world.gate_steps``) and a
step that would make two discs overlap deeper is not taken. A robot replayed alone (``bag.
replay``) cannot reproduce that refusal: it would step where the node held it. Here the robots
of a fleet bag are replayed the node's way: each robot's engine is prepared as for its own
replay (``bag.start``: its recorded start, applied input, noise stream), its
recorded commands are fed in receive order (``bag.feed.Feed``), and every tick of the recorded
timeline is one ``FleetEngine.tick`` of all robots present, so the refusals are the node's own
code's. No rule lives here: the loop is ``bag.replay``'s, with the fleet's tick.

Timeline: the union of the robots' compared ticks (a fleet node stamps every robot's outputs
of a tick with the one tick stamp). A robot joins at the tick its own replay starts from (its
first recorded odometry, the one before its first recorded applied input; or one period before
it with ``start='config'``) and leaves after its last recorded tick: a robot the recorder saw
late, or one added or removed live, is an obstacle only while it is recorded. Between two
timeline stamps the fleet is stepped by ``bag.spacing``'s rule (exactly the node's dt on its
grid). Each robot's result is the ``ReplayResult`` of its own replay: the same comparison
applies, robot by robot.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from robodyn_ros.bag.errors import ReplayError
from robodyn_ros.bag.feed import Feed
from robodyn_ros.bag.recording import Recording
from robodyn_ros.bag.replay import _check, _rows, _tick_times, PROGRESS_STEP, ReplayResult
from robodyn_ros.bag.spacing import Spacing, substep_dt, substeps
from robodyn_ros.bag.start import engine_at_start, from_first_input
from robodyn_ros.core import CoreError, RobotSpec, tick_period_ns, TickEngine
from robodyn_ros.core.fleet import FleetEngine

__all__ = ['FleetMember', 'replay_fleet']


@dataclass
class FleetMember:
    """One robot of a joint replay: its recording, spec and map (None: none)."""

    rec: Recording
    spec: RobotSpec
    grid: Any = None


@dataclass
class _Robot:
    """A robot during the joint replay: its engine, feed and what the loop kept."""

    name: str
    rec: Recording
    spec: RobotSpec
    start: str
    engine: TickEngine
    feed: Feed
    noise_skip: int
    ticks: list[int]
    previous: int
    states: list = field(default_factory=list)
    truth: list = field(default_factory=list)
    inputs: list = field(default_factory=list)
    twist: list = field(default_factory=list)
    change: list = field(default_factory=list)
    k: int = 0  # next compared tick
    steps: int = 0
    timed_out_ticks: int = 0
    cv: float = 0.0
    cw: float = 0.0
    last: tuple = (0.0, 0.0)
    result: Any = None  # the TickResult of the last step


def _prepare(name: str, member: FleetMember, start: str, max_skip: int) -> _Robot:
    """Check one robot's recording and prepare its engine and feed as its own replay does."""
    rec, spec = member.rec, member.spec
    try:
        robot_start, model = _check(rec, spec, start)
    except ReplayError as err:
        raise ReplayError(f'robot {name}: {err}') from None
    if robot_start == 'bag':
        rec = from_first_input(rec)
    engine, noise_skip = engine_at_start(rec, spec, model, robot_start, max_skip)
    engine.set_grid(member.grid)
    ticks, previous = _tick_times(rec, spec, robot_start)
    feed = Feed(rec, engine, spec.dt)
    if robot_start == 'bag':  # commands up to the first recorded tick are already in the hold
        feed.before_start(int(rec.odom_ns[0]))
    last = rec.odom_twist[0] if robot_start == 'bag' else (0.0, 0.0)
    return _Robot(name, rec, spec, robot_start, engine, feed, noise_skip,
                  np.asarray(ticks, dtype=np.int64).tolist(), previous,
                  last=(float(last[0]), float(last[1])))


def replay_fleet(members: Mapping[str, FleetMember], *, start: str = 'auto',
                 progress: Callable[[int, int], None] | None = None,
                 max_skip: int = 200_000) -> dict[str, ReplayResult]:
    """
    Replay a fleet's robots together through one ``FleetEngine`` (see the module docstring).

    :param members: robot name -> its recording, spec and map, in the fleet's order.
    :param start: as ``bag.replay.replay``'s, for every robot.
    :param progress: called as ``progress(done, total)`` over the timeline's stamps.
    :returns: robot name -> its ReplayResult, in the order of ``members``.
    :raises ReplayError: a robot's recording does not replay (the message names it), the
        robots tick at different rates, or a step failed.
    """
    robots = [_prepare(name, member, start, max_skip) for name, member in members.items()]
    if not robots:
        raise ReplayError('no robot to replay')
    rates = {robot.spec.publish_rate for robot in robots}
    if len(rates) > 1:
        raise ReplayError(f'the robots tick at different rates ({sorted(rates)} Hz); a fleet '
                          'node has one publish_rate')
    nominal = robots[0].spec.dt
    period_ns = tick_period_ns(robots[0].spec.publish_rate)
    joins: dict[int, list[_Robot]] = {}
    for robot in robots:
        joins.setdefault(robot.previous, []).append(robot)
    timeline = sorted({t for robot in robots for t in robot.ticks} | set(joins))
    fleet = FleetEngine()
    present: list[_Robot] = []
    t_sub = timeline[0]
    try:
        for i, stamp in enumerate(timeline):
            if i:
                interval = stamp - timeline[i - 1]
                n = substeps(interval, period_ns)
                dt = substep_dt(interval, n, period_ns, nominal)
                for j in range(1, n + 1):
                    t_sub = stamp if j == n else timeline[i - 1] + interval * j // n
                    _step(fleet, present, t_sub, None if dt == nominal else dt, dt)
            for robot in present:
                while robot.k < len(robot.ticks) and robot.ticks[robot.k] == stamp:
                    _keep(robot)
            for robot in joins.get(stamp, ()):
                fleet.insert(robot.name, robot.engine)
                present.append(robot)
                while robot.k < len(robot.ticks) and robot.ticks[robot.k] == stamp:
                    _keep(robot)  # a repeated first stamp: no step
            for robot in [r for r in present if r.k == len(r.ticks)]:
                fleet.remove(robot.name)  # its last recorded tick: no longer an obstacle
                present.remove(robot)
            if progress is not None and (i + 1) % PROGRESS_STEP == 0:
                progress(i + 1, len(timeline))
    except CoreError as err:
        raise ReplayError(f'tick at t={t_sub * 1e-9:.9f} s: {err}') from None
    if progress is not None:
        progress(len(timeline), len(timeline))
    return {robot.name: _result(robot, period_ns) for robot in robots}


def _step(fleet: FleetEngine, present: list[_Robot], t_ns: int, dt: float | None,
          length: float) -> None:
    """One fleet tick at ``t_ns``: every present robot's commands fed, then stepped together."""
    for robot in present:
        if robot.feed.next_ns <= t_ns:
            robot.feed.until(t_ns)
    results = fleet.tick(t_ns, dt)
    for robot in present:
        result = results[robot.name]
        robot.result = result
        v, w = result.odom_twist[0], result.odom_twist[2]
        robot.cv += length * abs(v - robot.last[0])
        robot.cw += length * abs(w - robot.last[1])
        robot.last = (v, w)
        robot.timed_out_ticks += result.timed_out
        robot.steps += 1


def _keep(robot: _Robot) -> None:
    """Keep the robot's state at its compared tick (the odometry's, as on its odom)."""
    result = robot.result
    if result is None:  # a repeated first stamp: the start state
        state, truth, u = robot.engine.odom_state, robot.engine.state, robot.engine.u_applied
    else:
        state, truth, u = result.odom, result.state, result.u_applied
    robot.states.append(state)
    robot.truth.append(truth)
    robot.inputs.append(u)
    robot.twist.append(robot.last)
    robot.change.append((robot.cv, robot.cw))
    robot.cv = robot.cw = 0.0
    robot.k += 1


def _result(robot: _Robot, period_ns: int) -> ReplayResult:
    """Return one robot's ReplayResult, as ``bag.replay.replay`` builds it."""
    rec, spec, engine = robot.rec, robot.spec, robot.engine
    ticks = np.asarray(robot.ticks, dtype=np.int64)
    applied = engine.counts.accepted
    if applied == 0 and len(rec.command_ns) and rec.command_kind != 'odometry':
        raise ReplayError(
            f'robot {robot.name}: none of the {len(rec.command_ns)} commands on '
            f'{rec.command_topic} was applied; nothing was replayed')
    starts = np.concatenate([[robot.previous], ticks[:-1]]).astype(np.int64) \
        if len(ticks) else np.zeros(0, dtype=np.int64)
    first = 1 if robot.start == 'bag' else 0
    model = engine.model
    return ReplayResult(
        spec=spec, recording=rec, start=robot.start, dt=spec.dt, t_ns=ticks,
        recorded_pose=rec.odom_pose[first:], recorded_twist=rec.odom_twist[first:],
        state=_rows(robot.states, model.n_states), u_applied=_rows(robot.inputs, model.n_inputs),
        twist=_rows(robot.twist, 2), timeouts=engine.counts.timeouts, resets=robot.feed.resets,
        noise_skip=robot.noise_skip, change=_rows(robot.change, 2),
        spacing=Spacing.of(ticks - starts, period_ns, robot.steps), applied_commands=applied,
        timed_out_ticks=robot.timed_out_ticks, truth=_rows(robot.truth, model.n_states),
        collisions=engine.counts.collisions)
