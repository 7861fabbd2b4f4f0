"""
Overflowing commands in the tick engine: refused like NaN, the held command and timeout run on.

Independent truths: a unicycle / diff_drive held at (v, 0) from x = 0 is at x = n v dt after n
ticks; with cmd_vel_timeout T it stops after the tick closing T since the last ACCEPTED
command, whatever was refused meanwhile; the wheel-speed map omega = (v +- omega L/2) / r.
"""

import math

import pytest
from robodyn_ros.core.commands import COMMAND_BOUND
from robodyn_ros.core.engine import RobotSpec, TickEngine

RATE = 50.0
DT = 1.0 / RATE
DT_NS = 20_000_000
TIMEOUT = 0.5
V = 0.3


def engine(model, **params):
    """Return a robot at the origin with a 0.5 s timeout."""
    return TickEngine(RobotSpec(model=model, params=params, cmd_vel_timeout=TIMEOUT,
                                publish_rate=RATE))


def run_with_refused_flood(eng, offer_bad, ticks=60):
    """Accept (V, 0) at tick 0, then offer a bad command before every later tick."""
    assert eng.offer_twist(V, 0.0, 0) is None
    xs, refusals = [], []
    for k in range(1, ticks + 1):
        if k > 1:
            refusals.append(offer_bad(eng, (k - 1) * DT_NS))
        xs.append(eng.tick(k * DT_NS - DT_NS).state[0])
    return xs, refusals


@pytest.mark.parametrize('model', ['unicycle', 'diff_drive', 'bicycle', 'unicycle_dynamic'])
@pytest.mark.parametrize('bad', [(1e308, 0.0), (0.0, 1e308), (-1e308, 1e308), (2e6, 0.0)])
def test_enormous_twist_refused_and_the_timeout_runs(model, bad):
    eng = engine(model)
    xs, refusals = run_with_refused_flood(eng, lambda e, t: e.offer_twist(*bad, t))
    assert all(r is not None and r.kind == 'out_of_range' for r in refusals)
    assert eng.counts.accepted == 1 and eng.counts.rejected == len(refusals)
    if model == 'unicycle_dynamic':
        return  # the speed ramps (one-step acceleration); the stop is what matters below
    # Tick k closes t = k dt (stamps t0 + (k-1) dt); the command accepted at 0 holds while
    # the tick stamp is within TIMEOUT, then the zero twist stops the robot.
    moving = [k for k in range(1, len(xs) + 1) if (k - 1) * DT <= TIMEOUT + 1e-12]
    for k in moving:
        assert xs[k - 1] == pytest.approx(k * V * DT, abs=1e-12)
    assert all(x == xs[moving[-1] - 1] for x in xs[moving[-1]:])


def test_unicycle_dynamic_stops_after_the_timeout_despite_the_flood():
    eng = engine('unicycle_dynamic')
    run_with_refused_flood(eng, lambda e, t: e.offer_twist(1e308, 0.0, t), ticks=60)
    assert eng.state[3] == 0.0 and eng.timed_out


def test_enormous_wheel_speeds_refused():
    eng = engine('diff_drive')
    refusal = eng.offer_wheel_speeds(1e308, 1e308, 0)
    assert refusal is not None and refusal.kind == 'out_of_range'
    assert '1e+06' in refusal.text and eng.counts.rejected == 1
    assert eng.offer_wheel_speeds(COMMAND_BOUND, COMMAND_BOUND, 0) is None


def test_twist_at_the_bound_is_accepted_and_stays_finite():
    eng = engine('diff_drive')
    assert eng.offer_twist(COMMAND_BOUND, -COMMAND_BOUND, 0) is None
    result = eng.tick(0)
    assert all(math.isfinite(v) for v in result.state + result.u_applied)
    r, half = 0.033, 0.08  # diff_drive defaults
    assert result.u_applied == pytest.approx([(COMMAND_BOUND - COMMAND_BOUND * half) / r,
                                              (COMMAND_BOUND + COMMAND_BOUND * half) / r])


def test_a_twist_whose_mapped_input_overflows_is_refused_like_nan():
    # A (finite) wheel radius so small that the inverse kinematics of a bounded command
    # overflow: the backstop refuses it as non-finite instead of holding it.
    eng = engine('diff_drive', wheel_radius=1e-305)
    assert eng.offer_twist(V, 0.0, 0) is None
    refusal = eng.offer_twist(1e5, 0.0, DT_NS)
    assert refusal is not None and refusal.kind == 'non_finite'
    assert 'non-finite input' in refusal.text
    assert eng.counts.accepted == 1 and eng.counts.rejected == 1
