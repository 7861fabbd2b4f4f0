"""
The replay's steps through ``TickEngine.run`` against the rule written out tick by tick.

The truth is the stepping rule of doc/bags.md ("Stepping at the recorded stamps") written
here as a plain loop over the compared ticks: each interval in ``bag.spacing``'s sub-steps,
the commands received up to a sub-step's time offered before it, a repeated stamp taking its
commands without a step, one ``TickEngine.advance`` per step; per tick the odometry's state,
the truth, the applied input, the body twist at its end and the sum of step * |change| of the
twist into it. ``replay()`` must give the same rows bit for bit on a recording with sub-steps,
a gap of more than eight periods, a repeated stamp with a command received at it, stale and
fresh stamps and a timeout.
"""

import numpy as np
import pytest
from robodyn_ros.bag.feed import Feed
from robodyn_ros.bag.recording import AT_TICK, Recording
from robodyn_ros.bag.replay import replay
from robodyn_ros.bag.spacing import substep_dt, substeps
from robodyn_ros.bag.start import engine_at_start
from robodyn_ros.core import get_model, RobotSpec, tick_period_ns

T0 = 1_000_000_000_000
DT_NS = 20_000_000


def recording(seed):
    """Return a twist recording with irregular odometry stamps and commands between them."""
    rng = np.random.default_rng(seed)
    gaps = [DT_NS] * 200
    for k, gap in ((20, 13_000_000), (21, 47_000_000), (60, 0), (90, 230_000_000),
                   (120, 3 * DT_NS), (150, 31_000_000), (151, 0), (170, 1)):
        gaps[k] = gap
    odom_ns = T0 + np.concatenate([[0], np.cumsum(gaps)]).astype(np.int64)
    command_ns, command, accept_ns = [], [], []
    for k in range(len(odom_ns) - 1):
        if 100 <= k < 140:  # silence: the 0.3 s timeout expires
            continue
        if k % 3 == 0 or k in (59, 60, 150, 151):
            receive = int(odom_ns[k]) + int(rng.integers(0, max(gaps[k], 1)))
            if k in (60, 151):
                receive = int(odom_ns[k + 1])  # at the repeated stamp itself
            command_ns.append(receive)
            command.append((0.3 + 0.2 * rng.uniform(-1, 1), rng.uniform(-1.5, 1.5)))
            stale = k % 27 == 0
            accept_ns.append(receive - 400_000_000 if stale else
                             (receive - 5_000_000 if k % 9 == 0 else AT_TICK))
    order = np.argsort(command_ns, kind='stable')
    n = len(odom_ns)
    return Recording(
        command_topic='/cmd_vel', command_kind='twist',
        command_ns=np.array(command_ns, dtype=np.int64)[order],
        command=np.array(command)[order], accept_ns=np.array(accept_ns, dtype=np.int64)[order],
        odom_topic='/odom', odom_ns=odom_ns, odom_pose=np.zeros((n, 3)),
        odom_twist=np.zeros((n, 2)))


def by_hand(rec, spec, start):
    """Step by the rule tick by tick (one ``advance`` per step); return the rows per tick."""
    model = get_model(spec.model)
    engine, _ = engine_at_start(rec, spec, model, start, 0)
    feed = Feed(rec, engine, spec.dt)
    period, nominal = tick_period_ns(spec.publish_rate), spec.dt
    if start == 'bag':  # the first recorded tick is the start, the commands up to it held
        feed.before_start(int(rec.odom_ns[0]))
        ticks, previous = rec.odom_ns[1:].tolist(), int(rec.odom_ns[0])
    else:  # the first recorded tick is the node's first, one period after the start
        ticks, previous = rec.odom_ns.tolist(), int(rec.odom_ns[0]) - period
    state, u_applied, truth = engine.odom_state, engine.u_applied, engine.state
    last_v = last_w = 0.0
    rows = {'state': [], 'truth': [], 'u': [], 'twist': [], 'change': []}
    timed_out_ticks = steps = 0
    for t_ns in ticks:
        interval, start = t_ns - previous, previous
        previous = t_ns
        n = 1 if interval == period else substeps(interval, period)
        dt = nominal if interval == period else (substep_dt(interval, n, period, nominal)
                                                 if n else 0.0)
        cv = cw = 0.0
        for i in range(1, n + 1):
            t_sub = t_ns if i == n else start + interval * i // n
            feed.until(t_sub)
            state, u_applied, odom_twist, timed_out, truth = engine.advance(t_sub, dt)
            v, w = odom_twist[0], odom_twist[2]
            cv += dt * abs(v - last_v)
            cw += dt * abs(w - last_w)
            last_v, last_w = v, w
            timed_out_ticks += timed_out
        steps += n
        if n == 0:
            feed.until(t_ns)
        rows['state'].append(state)
        rows['truth'].append(truth)
        rows['u'].append(u_applied)
        rows['twist'].append((last_v, last_w))
        rows['change'].append((cv, cw))
    return rows, engine, timed_out_ticks, steps


def bits(rows):
    """Return the bytes of rows as float64: -0.0 and 0.0 differ."""
    return np.ascontiguousarray(np.asarray(rows, dtype=float)).tobytes()


@pytest.mark.parametrize('spec, start', [
    (RobotSpec(model='diff_drive', cmd_vel_timeout=0.3), 'bag'),
    (RobotSpec(model='unicycle_dynamic', cmd_vel_timeout=0.3, noise_std=(1e-3,) * 4,
               noise_seed=2), 'config'),
], ids=['diff_drive from the bag', 'unicycle_dynamic with noise from the config'])
def test_replay_is_the_stepping_rule_tick_by_tick(spec, start):
    rec = recording(4)
    rows, engine, timed_out_ticks, steps = by_hand(rec, spec, start)
    result = replay(rec, spec, start=start)
    assert bits(result.state) == bits(rows['state'])
    assert bits(result.truth) == bits(rows['truth'])
    assert bits(result.u_applied) == bits(rows['u'])
    assert bits(result.twist) == bits(rows['twist'])
    assert bits(result.change) == bits(rows['change'])
    assert (result.timed_out_ticks, result.spacing.steps, result.timeouts) == (
        timed_out_ticks, steps, engine.counts.timeouts)
    assert result.applied_commands == engine.counts.accepted
    # What the recording exercised: a timeout, stale commands, sub-steps and a long gap.
    assert engine.counts.timeouts >= 1 and engine.counts.stale >= 1
    assert 0 < timed_out_ticks and steps > len(rec.odom_ns) + 8
