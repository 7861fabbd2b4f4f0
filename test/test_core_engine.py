"""
The per-robot tick engine in-process (no DDS): every rule it owns, against hand-written truth.

Each test drives ``core.engine.TickEngine`` the way the node's tick and the replay loop do
(commands offered at a tick stamp, then ``tick``) and checks the outcome against a closed
form (``closed_forms.arc``) or a count worked out by hand in the test: the tick at which a
command takes effect, times out, is refused as stale; what a timed-out or reset robot applies.
"""

import math

from closed_forms import arc
import numpy as np
import pytest
from robodyn_ros.core import (
    CoreError, InputLimits, RobotSpec, stamp_is_stale, TickEngine, TwistLimits)

T0 = 1_000_000_000_000  # [ns] an arbitrary clock origin (the node's clock at its first tick)
DT_NS = 20_000_000  # 50 Hz
DT = 0.02


def tick_ns(k):
    """Stamp [ns] of tick k."""
    return T0 + k * DT_NS


def run(engine, ticks, first=1):
    """Tick ``ticks`` times from tick ``first``; return the results."""
    return [engine.tick(tick_ns(k)) for k in range(first, first + ticks)]


def test_a_held_twist_drives_the_closed_form_arc_from_the_next_tick():
    v, w = 0.4, 0.3
    engine = TickEngine(RobotSpec(model='unicycle', cmd_vel_timeout=0.0, x0=(1.0, -2.0, 0.5)))
    assert engine.offer_twist(v, w, tick_ns(1)) is None
    results = run(engine, 200)
    pose = arc((1.0, -2.0, 0.5), v, w, 200 * DT)
    assert results[-1].state == pytest.approx(pose, abs=1e-12)
    assert results[0].u_applied == [v, w] and results[0].twist == (v, 0.0, w)
    # Only the first tick after the offer applies a new command.
    assert [r.fresh for r in results[:3]] == [True, False, False]
    assert engine.counts.accepted == 1 and engine.counts.steps == 200


def test_timeout_counts_from_the_acceptance_and_means_a_zero_twist():
    # Timeouts of 0.51 s (not 0.5) in these tests keep every age 10 ms from the boundary,
    # where the comparison in seconds would depend on the rounding of the clock origin.
    v = 0.5
    engine = TickEngine(RobotSpec(model='unicycle', cmd_vel_timeout=0.51))
    engine.offer_twist(v, 0.0, tick_ns(1))
    results = run(engine, 60)
    # Accepted at tick 1; tick k is (k - 1) * 20 ms later: moving while that is <= 0.51 s,
    # i.e. ticks 1..26, then stopped.
    moving = [r.u_applied != [0.0, 0.0] for r in results]
    assert moving == [True] * 26 + [False] * 34
    assert [r.timed_out for r in results] == [False] * 26 + [True] * 34
    assert results[-1].state[0] == pytest.approx(26 * v * DT, abs=1e-12)
    assert results[-1].twist == (0.0, 0.0, 0.0)
    assert engine.counts.timeouts == 1 and engine.timed_out
    engine.offer_twist(v, 0.0, tick_ns(61))  # a new command moves the robot again
    assert engine.tick(tick_ns(61)).u_applied == [v, 0.0]
    assert not engine.timed_out


def test_timeout_zero_holds_the_command_forever():
    engine = TickEngine(RobotSpec(model='unicycle', cmd_vel_timeout=0.0))
    engine.offer_twist(0.1, 0.0, tick_ns(1))
    results = run(engine, 1000)
    assert not any(r.timed_out for r in results)
    assert results[-1].state[0] == pytest.approx(1000 * 0.1 * DT, abs=1e-12)


def test_a_timed_out_robot_brakes_at_the_twist_acceleration_limit():
    # diff_drive with |dv/dt| <= 1 m/s^2 on the twist: the zero twist of a timeout is limited
    # like any twist, so the speed falls by 1 * dt per tick after the timeout: 0.1 -> 0.
    r, sep = 0.05, 0.2
    spec = RobotSpec(model='diff_drive', params={'wheel_radius': r, 'wheel_separation': sep},
                     cmd_vel_timeout=0.11, twist_limits=TwistLimits(linear_rate=1.0))
    engine = TickEngine(spec)
    engine.offer_twist(0.1, 0.0, tick_ns(1))
    results = run(engine, 20)
    speeds = [res.twist[0] for res in results]
    # Ramp up 0.02 per tick to 0.1 (ticks 1..5), held to tick 6 (0.1 s after acceptance),
    # then the timeout (tick 7, 0.12 s > 0.11 s): down 0.02 per tick.
    expected = [0.02, 0.04, 0.06, 0.08, 0.1, 0.1, 0.08, 0.06, 0.04, 0.02] + [0.0] * 10
    assert speeds == pytest.approx(expected, abs=1e-12)
    assert results[6].timed_out and results[6].clipped


def test_a_timed_out_bicycle_keeps_its_steering_angle():
    # steering_input yaw_rate: at v = 0 the angle phi is held (atan(w L / v) is undefined).
    spec = RobotSpec(model='bicycle', params={'wheelbase': 0.5}, cmd_vel_timeout=0.1)
    engine = TickEngine(spec)
    v, w = 1.0, 0.8
    engine.offer_twist(v, w, tick_ns(1))
    results = run(engine, 10)
    phi = math.atan(w * 0.5 / v)
    assert results[0].u_applied == pytest.approx([v, phi], abs=1e-15)
    assert results[-1].timed_out
    assert results[-1].u_applied == pytest.approx([0.0, phi], abs=1e-15)


def test_stale_stamps_are_refused_and_fresh_ones_time_out_from_their_stamp():
    engine = TickEngine(RobotSpec(model='unicycle', cmd_vel_timeout=0.51))
    now = tick_ns(1)
    refusal = engine.offer_twist(1.0, 0.0, now, stamp_ns=now - 600_000_000)  # 0.6 s old
    assert refusal is not None and refusal.kind == 'stale'
    assert refusal.text == 'stamped 0.600 s ago, older than cmd_vel_timeout (0.51 s)'
    assert engine.tick(now).u_applied == [0.0, 0.0]
    assert (engine.counts.stale, engine.counts.rejected, engine.counts.accepted) == (1, 1, 0)
    # 0.3 s old: accepted at its stamp, so it times out 0.21 s after this tick (11th tick).
    assert engine.offer_twist(1.0, 0.0, tick_ns(2), stamp_ns=tick_ns(2) - 300_000_000) is None
    results = run(engine, 15, first=2)
    assert [r.u_applied[0] for r in results] == [1.0] * 11 + [0.0] * 4
    # A stamp in the future is accepted at the tick (its timeout runs from the tick).
    engine.offer_twist(1.0, 0.0, tick_ns(20), stamp_ns=tick_ns(20) + 10**9)
    results = run(engine, 30, first=20)
    assert [r.u_applied[0] for r in results] == [1.0] * 26 + [0.0] * 4


def test_zero_stamp_is_now_and_timeout_zero_accepts_any_age():
    assert not stamp_is_stale(0, tick_ns(100), 0.5)
    assert stamp_is_stale(tick_ns(0), tick_ns(26), 0.5)  # 0.52 s > 0.5 s
    assert not stamp_is_stale(tick_ns(0), tick_ns(25), 0.5)  # exactly 0.5 s: not older
    assert not stamp_is_stale(1, tick_ns(10**6), 0.0)
    engine = TickEngine(RobotSpec(model='unicycle', cmd_vel_timeout=0.0))
    assert engine.offer_twist(0.2, 0.0, tick_ns(1), stamp_ns=1) is None


def test_non_finite_commands_are_refused_and_change_nothing():
    engine = TickEngine(RobotSpec(model='unicycle', cmd_vel_timeout=0.0))
    engine.offer_twist(0.3, 0.0, tick_ns(1))
    for bad in (math.nan, math.inf, -math.inf):
        assert engine.offer_twist(bad, 0.0, tick_ns(1)).kind == 'non_finite'
        assert engine.offer_input([0.0, bad], tick_ns(1)).kind == 'non_finite'
    assert engine.counts.rejected == 6 and engine.counts.accepted == 1
    assert engine.tick(tick_ns(1)).u_applied == [0.3, 0.0]


def test_wheel_speeds_are_held_as_an_input_then_time_out_to_a_zero_twist():
    r, sep, left, right = 0.033, 0.16, 5.0, 7.0
    spec = RobotSpec(model='diff_drive', params={'wheel_radius': r, 'wheel_separation': sep},
                     cmd_vel_timeout=0.5)
    engine = TickEngine(spec)
    engine.offer_wheel_speeds(left, right, tick_ns(1))
    results = run(engine, 30)
    v, w = r * (right + left) / 2, r * (right - left) / sep  # forward kinematics
    assert results[0].u_applied == [right, left]  # input order (omega_r, omega_l)
    assert results[0].twist == pytest.approx((v, 0.0, w), abs=1e-15)
    assert results[25].state == pytest.approx(arc((0.0, 0.0, 0.0), v, w, 26 * DT), abs=1e-12)
    assert results[26].timed_out and results[26].u_applied == [0.0, 0.0]
    with pytest.raises(CoreError, match='diff_drive'):
        TickEngine(RobotSpec(model='unicycle')).offer_wheel_speeds(1.0, 1.0, tick_ns(1))


def test_input_limits_clip_and_are_counted_once_per_command():
    spec = RobotSpec(model='unicycle', cmd_vel_timeout=0.0,
                     limits=InputLimits((-0.5, -1.0), (0.5, 1.0), (math.nan, math.nan)))
    engine = TickEngine(spec)
    engine.offer_twist(2.0, -3.0, tick_ns(1))
    results = run(engine, 5)
    assert all(r.u_applied == [0.5, -1.0] and r.clipped for r in results)
    assert (engine.counts.clipped, engine.counts.limited_ticks) == (1, 5)
    assert results[-1].state == pytest.approx(arc((0.0, 0.0, 0.0), 0.5, -1.0, 5 * DT),
                                              abs=1e-12)


def test_reset_and_teleport_put_the_robot_at_rest_and_count_the_epoch():
    x0 = (0.5, 0.25, -1.0)
    engine = TickEngine(RobotSpec(model='unicycle', cmd_vel_timeout=0.0, x0=x0,
                                  limits=InputLimits((-9, -9), (9, 9), (1.0, math.nan))))
    engine.offer_twist(0.02, 0.1, tick_ns(1))
    run(engine, 10)
    assert engine.u_applied == pytest.approx([0.02, 0.1])
    assert engine.reset() == list(x0) and engine.epoch == 1
    result = engine.tick(tick_ns(11))  # the held command was dropped: at rest
    assert result.state == pytest.approx(x0, abs=0) and result.u_applied == [0.0, 0.0]
    assert not result.timed_out and result.epoch == 1
    # After the reset the rate limit starts from rest: 1 m/s^2 * dt per tick.
    engine.offer_twist(0.05, 0.0, tick_ns(12))
    assert [r.u_applied[0] for r in run(engine, 3, first=12)] == pytest.approx(
        [0.02, 0.04, 0.05])
    assert engine.teleport(3.0, 4.0, math.pi / 2) == [3.0, 4.0, math.pi / 2]
    assert engine.tick(tick_ns(15)).state == [3.0, 4.0, math.pi / 2]
    assert engine.epoch == 2


def test_teleport_of_a_model_with_a_speed_state_starts_at_rest():
    engine = TickEngine(RobotSpec(model='unicycle_dynamic', cmd_vel_timeout=0.0))
    engine.offer_twist(1.0, 0.0, tick_ns(1))
    run(engine, 5)
    assert engine.state[3] == pytest.approx(1.0)  # the speed reached the command
    assert engine.teleport(1.0, 2.0, 0.0) == [1.0, 2.0, 0.0, 0.0]


def test_a_command_outside_the_domain_drives_the_last_input():
    engine = TickEngine(RobotSpec(model='bicycle', cmd_vel_timeout=0.0))
    engine.offer_input([1.0, 0.3], tick_ns(1))
    engine.tick(tick_ns(1))
    engine.offer_input([1.0, 2.0], tick_ns(2))  # |phi| >= pi/2: outside the model's domain
    result = engine.tick(tick_ns(2))
    assert result.refusal is not None and 'phi' in str(result.refusal)
    assert result.u_applied == [1.0, 0.3]


def test_a_clock_jump_keeps_the_held_commands_age():
    engine = TickEngine(RobotSpec(model='unicycle', cmd_vel_timeout=0.51))
    engine.offer_twist(1.0, 0.0, tick_ns(1))
    run(engine, 10)  # 0.18 s old
    engine.shift_clock(-10**10)  # the clock jumped back 10 s
    back = [engine.tick(tick_ns(k) - 10**10) for k in range(11, 30)]
    # Still moving until 0.51 s after acceptance on the shifted clock: ticks 11..26.
    assert [r.u_applied[0] for r in back] == [1.0] * 16 + [0.0] * 3


def test_reconfigure_changes_live_values_and_refuses_fixed_ones():
    spec = RobotSpec(model='unicycle', cmd_vel_timeout=0.5)
    engine = TickEngine(spec)
    engine.offer_twist(1.0, 0.0, tick_ns(1))
    engine.reconfigure(RobotSpec(model='unicycle', cmd_vel_timeout=0.0,
                                 limits=InputLimits((-0.25, -1), (0.25, 1), (math.nan,) * 2)))
    results = run(engine, 40)
    assert all(r.u_applied == [0.25, 0.0] for r in results)  # new limit, no timeout
    for fixed in ({'model': 'diff_drive'}, {'publish_rate': 100.0}, {'noise_seed': 3},
                  {'method': 'euler'}):
        with pytest.raises(CoreError, match='cannot change'):
            engine.reconfigure(RobotSpec(**{'model': 'unicycle', **fixed}))
    with pytest.raises(CoreError):
        engine.reconfigure(RobotSpec(model='unicycle', noise_std=(1.0,)))
    assert engine.spec.cmd_vel_timeout == 0.0 and engine.tick(tick_ns(41)).u_applied[0] == 0.25


def test_a_timed_out_robot_stays_stopped_when_the_timeout_is_reconfigured():
    """Disabling or raising cmd_vel_timeout live does not revive the old command (#9)."""
    v, w = 0.3, 0.4
    engine = TickEngine(RobotSpec(model='unicycle', cmd_vel_timeout=0.5))
    engine.offer_twist(v, 0.0, tick_ns(1))
    results = run(engine, 30)  # accepted at tick 1: ticks 1..26 move (age 0.5 s is not more)
    assert [r.u_applied[0] for r in results] == [v] * 26 + [0.0] * 4
    rest = results[-1].state
    assert rest == pytest.approx(arc((0.0, 0.0, 0.0), v, 0.0, 26 * DT), abs=1e-12)
    for k, timeout in ((31, 0.0), (41, 100.0)):  # disabled, then longer than the age
        engine.reconfigure(RobotSpec(model='unicycle', cmd_vel_timeout=timeout))
        for r in run(engine, 10, first=k):
            assert r.state == rest and r.u_applied == [0.0, 0.0] and r.twist == (0.0, 0.0, 0.0)
    # A new command drives again, from where the robot stopped (timeout now 100 s).
    engine.offer_twist(v, w, tick_ns(51))
    results = run(engine, 20, first=51)
    assert results[-1].state == pytest.approx(arc(tuple(rest), v, w, 20 * DT), abs=1e-12)


def test_same_seed_same_commands_bit_identical_and_noise_draws_skip():
    spec = RobotSpec(model='diff_drive', noise_std=(0.01, 0.01, 0.02), noise_seed=11,
                     cmd_vel_timeout=0.0)
    a, b = TickEngine(spec), TickEngine(spec)
    for engine in (a, b):
        engine.offer_twist(0.2, 0.5, tick_ns(1))
    assert [r.state for r in run(a, 50)] == [r.state for r in run(b, 50)]
    # A replay that starts after the node made 7 steps skips their draws: its first noisy
    # step at rest equals the 8th of a robot at rest from the start.
    at_rest = TickEngine(spec)
    steps = [np.array(r.state) for r in run(at_rest, 8)]
    skipped = TickEngine(spec, x0=steps[6].tolist())
    skipped.skip_noise_draws(7)
    assert skipped.state == steps[6].tolist() and skipped.u_applied == [0.0, 0.0]
    assert skipped.tick(tick_ns(8)).state == steps[7].tolist()


def test_invalid_specs_are_refused_with_the_reason():
    with pytest.raises(CoreError, match='publish_rate'):
        TickEngine(RobotSpec(model='unicycle', publish_rate=0.0))
    with pytest.raises(CoreError, match='x0'):
        TickEngine(RobotSpec(model='unicycle', x0=(0.0, 0.0)))
    with pytest.raises(CoreError):
        TickEngine(RobotSpec(model='no_such_model'))


def test_an_ackermann_command_is_the_bicycle_input_checked_like_a_twist():
    """offer_ackermann: (speed, steering_angle) held as (v, phi); absurd or NaN refused."""
    engine = TickEngine(RobotSpec(model='bicycle', cmd_vel_timeout=0.0))
    assert engine.offer_ackermann(0.5, 0.2, tick_ns(1)) is None
    for bad in ((2e6, 0.2), (0.5, -2e6)):
        assert engine.offer_ackermann(*bad, tick_ns(1)).kind == 'out_of_range'
    assert engine.offer_ackermann(math.nan, 0.2, tick_ns(1)).kind == 'non_finite'
    assert engine.counts.rejected == 3 and engine.counts.accepted == 1
    assert engine.tick(tick_ns(1)).u_applied == [0.5, 0.2]
