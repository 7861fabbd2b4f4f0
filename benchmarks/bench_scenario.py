"""
Wall time of a 60 s scenario in lockstep and paced as fast as possible; the fixture's start-up.

Run: ``./robodyn bench bench_scenario [--seconds 60] [--rounds 1]``.

The scenario is examples/scenarios/three_goals.yaml (the go_to_goal controller in a process
of its own) with its goals repeated (back and forth along its own legs) so that it runs the
full ``--seconds`` of simulated time. Rows: ``lockstep`` (each tick waits for the
controller's command); ``paced 0`` (``real_time_factor: 0``, the node as fast as it goes,
the controller keeping up as it can: the criteria then judge a different run); ``start`` is
``Sim.start()`` (sim_node up, its step service matched) and ``process`` is ``start_process``
of the controller until the node has matched its readers. The load average is printed
beside each row.
"""

import argparse
import dataclasses
import os
import pathlib
import sys
import time

from robodyn_ros.testing import scenario
from robodyn_ros.testing.sim import Sim

SCENARIO = pathlib.Path(__file__).resolve().parent.parent / 'examples' / 'scenarios' / \
    'three_goals.yaml'


def load() -> str:
    """Return the 1-minute load average."""
    return f'{os.getloadavg()[0]:.1f}'


def run(base: scenario.Scenario, seconds: float, lockstep: bool) -> None:
    """Run the scenario for ``seconds`` simulated; print wall time and what it judged."""
    # back and forth on the scenario's own legs: 1, 2, 3, 2, 1, 2, ...
    goals = {name: dataclasses.replace(g, points=(g.points + g.points[1:2]) * 10)
             for name, g in base.goals.items()}
    item = dataclasses.replace(base, duration=seconds, goals=goals, lockstep=lockstep,
                               real_time_factor=0.0)
    outcome = scenario.run(item)
    print(f'{"lockstep" if lockstep else "paced 0":10s} {outcome.sim_time:7.2f} s simulated in '
          f'{outcome.wall_time:6.2f} s wall (x{outcome.sim_time / outcome.wall_time:5.1f}), '
          f'misses {len(outcome.misses)}, '
          f'goals: {[c.measured for c in outcome.checks if c.criterion == "reach_by"]}, '
          f'path {outcome.metrics[""]["path_length"]:.2f} m, '
          f'collisions {outcome.metrics[""]["collisions"]:g}, load {load()}', flush=True)


def startup() -> None:
    """Time the fixture's start-up and a controller's start."""
    t0 = time.monotonic()
    with Sim('unicycle', params={'publish_rate': 20.0}) as sim:
        t1 = time.monotonic()
        sim.start_process([sys.executable, str(SCENARIO.parent.parent / 'go_to_goal.py')])
        t2 = time.monotonic()
    t3 = time.monotonic()
    print(f'start {t1 - t0:5.2f} s, process {t2 - t1:5.2f} s, close {t3 - t2:5.2f} s, '
          f'load {load()}', flush=True)


def main() -> None:
    """Measure the rows of the module docstring."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seconds', type=float, default=60.0)
    parser.add_argument('--rounds', type=int, default=1)
    args = parser.parse_args()
    base = scenario.load(SCENARIO)
    for _ in range(args.rounds):
        startup()
        run(base, args.seconds, lockstep=True)
        run(base, args.seconds, lockstep=False)


if __name__ == '__main__':
    main()
