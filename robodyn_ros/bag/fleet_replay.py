"""
A fleet bag's robots replayed together: one ``core.fleet.FleetEngine``, as in the fleet node.

Robots with a footprint stop each other in the fleet node: after each tick's step,
``FleetEngine.tick`` gates every footprint against the others (``core.world.gate_steps``) and a
step that would make two discs overlap deeper is not taken. A robot replayed alone (``bag.
replay``) cannot reproduce that refusal: it would step where the node held it. Here the robots
of a fleet bag are replayed the node's way: each robot's engine is prepared by its own
replay's first steps (``bag.replay.begin``: its recorded start, applied input, noise stream), its
recorded commands are fed in receive order (``bag.feed.Feed``), and every tick of the recorded
timeline is one ``FleetEngine.tick`` of all robots present, so the refusals are the node's own
code's. No rule lives here: the loop is ``bag.replay``'s, with the fleet's tick.

Timeline: the union of the robots' compared ticks (a fleet node stamps every robot's outputs
of a tick with the one tick stamp). A robot joins at the tick its own replay starts from (its
first recorded odometry, the one before its first recorded applied input; or one period before
it with ``start='config'``) and leaves after its last recorded tick: a robot the recorder saw
late, or one added or removed live, is an obstacle only while it is recorded. Between two
timeline stamps the fleet is stepped by ``bag.spacing``'s rule (exactly the node's dt on its
grid). Each robot's result is built as its own replay's (``Begun.result``): the same
comparison applies, robot by robot.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from robodyn_ros.bag.errors import ReplayError
from robodyn_ros.bag.recording import Recording
from robodyn_ros.bag.replay import begin, Begun, PROGRESS_STEP, ReplayResult
from robodyn_ros.bag.spacing import substep_times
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
    """A robot during the joint replay: its start (engine, feed, ticks) and what the loop kept."""

    name: str
    begun: Begun
    ticks: list[int]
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

    @property
    def engine(self) -> TickEngine:
        """Return the robot's engine."""
        return self.begun.engine


def _prepare(name: str, member: FleetMember, start: str, max_skip: int) -> _Robot:
    """Check one robot's recording and prepare its engine and feed as its own replay does."""
    try:
        begun = begin(member.rec, member.spec, start, max_skip, member.grid)
    except ReplayError as err:
        raise ReplayError(f'robot {name}: {err}') from None
    return _Robot(name, begun, begun.ticks.tolist(), last=begun.last)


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
    rates = {robot.begun.spec.publish_rate for robot in robots}
    if len(rates) > 1:
        raise ReplayError(f'the robots tick at different rates ({sorted(rates)} Hz); a fleet '
                          'node has one publish_rate')
    nominal = robots[0].begun.spec.dt
    period_ns = tick_period_ns(robots[0].begun.spec.publish_rate)
    joins: dict[int, list[_Robot]] = {}
    for robot in robots:
        joins.setdefault(robot.begun.previous, []).append(robot)
    timeline = sorted({t for robot in robots for t in robot.ticks} | set(joins))
    fleet = FleetEngine()
    present: list[_Robot] = []
    t_sub = timeline[0]
    try:
        for i, stamp in enumerate(timeline):
            if i:
                times, dt = substep_times(stamp, stamp - timeline[i - 1], period_ns, nominal)
                for t_sub in times:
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
    return {robot.name: robot.begun.result(period_ns, robot, f'robot {robot.name}: ')
            for robot in robots}


def _step(fleet: FleetEngine, present: list[_Robot], t_ns: int, dt: float | None,
          length: float) -> None:
    """One fleet tick at ``t_ns``: every present robot's commands fed, then stepped together."""
    for robot in present:
        feed = robot.begun.feed
        if feed.next_ns <= t_ns:
            feed.until(t_ns)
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
