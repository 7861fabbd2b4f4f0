"""
The tick engine in a world: footprint collisions, the wheel odometry beside the truth, frames.

Truths written here: where a disc driven at a wall at constant speed must stop (the last
tick whose step keeps it off the wall), the closed-form arc (closed_forms.arc) a wheel scale
error makes the odometry trace while the truth drives straight, and planar pose composition
(map -> odom ⊕ odom = truth) done by hand.
"""

import math

from closed_forms import arc
import numpy as np
import pytest
from robodyn_ros.core import OccupancyGrid, RobotSpec, TickEngine

T0 = 1_000_000_000_000  # [ns]
DT_NS = 20_000_000
DT = 0.02
WALL_X = 1.0  # [m] the face of the wall


def wall_grid():
    """Cells with x >= 1.0 m occupied (0.05 m cells over [0, 2] x [-1, 1] m)."""
    occ = np.zeros((40, 40), dtype=bool)
    occ[:, 20:] = True
    return OccupancyGrid(occ, 0.05, (0.0, -1.0, 0.0))


def run(engine, ticks, first=1):
    """Tick ``ticks`` times from tick ``first``; return the results."""
    return [engine.tick(T0 + k * DT_NS) for k in range(first, first + ticks)]


def compose(a, b):
    """Return a ⊕ b of planar poses, by hand."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return (a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1],
            math.atan2(math.sin(a[2] + b[2]), math.cos(a[2] + b[2])))


def test_driven_into_a_wall_the_robot_stops_at_the_footprint_distance():
    v, r = 0.3, 0.2
    engine = TickEngine(RobotSpec(model='unicycle', cmd_vel_timeout=0.0, footprint_radius=r,
                                  x0=(0.1, 0.0, 0.0)))
    engine.set_grid(wall_grid())
    engine.offer_twist(v, 0.0, T0)
    results = run(engine, 200)
    # Step k ends at 0.1 + k v dt; it is taken while that keeps x + r <= 1.0.
    k_last = math.floor((WALL_X - r - 0.1) / (v * DT) + 1e-9)
    stop = 0.1 + k_last * v * DT
    assert results[-1].state[0] == pytest.approx(stop, abs=1e-12)
    assert WALL_X - r - v * DT < stop <= WALL_X - r
    assert [r_.blocked for r_ in results] == [False] * k_last + [True] * (200 - k_last)
    assert engine.counts.collisions == 200 - k_last
    blocked = results[-1]
    assert blocked.twist == (0.0, 0.0, 0.0) and blocked.u_applied == [v, 0.0]
    assert blocked.odom == blocked.state  # no encoder errors: odom is the truth
    # Backing away is always allowed.
    engine.offer_twist(-v, 0.0, T0 + 201 * DT_NS)
    back = run(engine, 10, first=201)
    assert not any(r_.blocked for r_ in back)
    assert back[-1].state[0] == pytest.approx(stop - 10 * v * DT, abs=1e-12)


def test_without_a_grid_or_a_radius_nothing_collides():
    for radius, grid in ((0.2, None), (0.0, wall_grid())):
        engine = TickEngine(RobotSpec(model='unicycle', cmd_vel_timeout=0.0,
                                      footprint_radius=radius))
        engine.set_grid(grid)
        engine.offer_twist(1.0, 0.0, T0)
        assert run(engine, 100)[-1].state[0] == pytest.approx(2.0, abs=1e-12)
        assert engine.counts.collisions == 0


def test_errors_off_the_odometry_is_the_truth_bit_for_bit():
    rng = np.random.default_rng(2)
    for model in ('unicycle', 'diff_drive', 'bicycle', 'unicycle_dynamic'):
        x0 = (0.3, -0.2, 1.0) + (0.0,) * (model == 'unicycle_dynamic')
        engine = TickEngine(RobotSpec(model=model, cmd_vel_timeout=0.0, x0=x0))
        plain = TickEngine(RobotSpec(model=model, cmd_vel_timeout=0.0, x0=x0))
        assert not engine.odometry_drifts
        for k in range(1, 150):
            if k % 10 == 1:
                v, w = rng.uniform(-1, 1, 2)
                engine.offer_twist(v, w, T0 + k * DT_NS)
                plain.offer_twist(v, w, T0 + k * DT_NS)
            a, b = engine.tick(T0 + k * DT_NS), plain.tick(T0 + k * DT_NS)
            assert a.odom == a.state == b.state and a.odom_twist == a.twist


def test_a_wheel_scale_error_makes_the_odometry_drift_on_its_arc():
    r, b, v = 0.033, 0.16, 0.2
    e_r, e_l = 0.03, 0.0
    engine = TickEngine(RobotSpec(model='diff_drive', cmd_vel_timeout=0.0,
                                  params={'wheel_radius': r, 'wheel_separation': b},
                                  encoder_scale=(e_r, e_l)))
    assert engine.odometry_drifts
    engine.offer_twist(v, 0.0, T0)
    results = run(engine, 300)
    w = v / r  # both wheels [rad/s]
    truth = arc((0.0, 0.0, 0.0), v, 0.0, 300 * DT)
    odom = arc((0.0, 0.0, 0.0), r * w * (2 + e_r + e_l) / 2, r * w * (e_r - e_l) / b, 300 * DT)
    assert results[-1].state == pytest.approx(truth, abs=1e-12)
    assert results[-1].odom == pytest.approx(odom, abs=1e-9)
    assert results[-1].odom_twist[0] == pytest.approx(v * (1 + e_r / 2), abs=1e-12)


def test_blocked_wheels_do_not_move_the_odometry():
    engine = TickEngine(RobotSpec(model='diff_drive', cmd_vel_timeout=0.0, footprint_radius=0.2,
                                  encoder_std=(0.05, 0.05), encoder_seed=4, x0=(0.5, 0.0, 0.0)))
    engine.set_grid(wall_grid())
    engine.offer_twist(0.2, 0.0, T0)
    results = run(engine, 200)
    stuck = [r_ for r_ in results if r_.blocked]
    assert len(stuck) > 50
    assert all(r_.odom == stuck[0].odom for r_ in stuck)
    assert all(r_.odom_twist == (0.0, 0.0, 0.0) for r_ in stuck)


def test_initialpose_in_the_map_frame_moves_map_to_odom_not_the_odometry():
    engine = TickEngine(RobotSpec(model='unicycle', cmd_vel_timeout=0.0))
    engine.offer_twist(0.5, 0.2, T0)
    odom_before = run(engine, 50)[-1].odom
    target = (2.0, 1.0, 0.5)
    assert engine.place_in_map(*target) == list(target)
    after = run(engine, 1, first=51)[0]    # at rest: the held command was dropped
    assert after.state == pytest.approx(target, abs=1e-12)
    assert after.odom == pytest.approx(odom_before, abs=1e-12)
    assert compose(engine.map_to_odom, after.odom) == pytest.approx(target, abs=1e-12)
    # Driving on: the odometry and the truth move together, map -> odom stays.
    engine.offer_twist(0.4, -0.3, T0 + 52 * DT_NS)
    last = run(engine, 40, first=52)[-1]
    assert compose(engine.map_to_odom, last.odom) == pytest.approx(last.state, abs=1e-9)
    assert last.state == pytest.approx(arc(target, 0.4, -0.3, 40 * DT), abs=1e-9)
    # A teleport in the odom frame keeps map -> odom; a reset makes it the identity.
    t_map_odom = engine.map_to_odom
    engine.teleport(1.0, 1.0, 0.0)
    assert engine.map_to_odom == t_map_odom
    assert engine.state == pytest.approx(compose(t_map_odom, (1.0, 1.0, 0.0)), abs=1e-12)
    assert engine.odom_state == pytest.approx([1.0, 1.0, 0.0], abs=1e-12)
    engine.reset()
    assert engine.map_to_odom == (0.0, 0.0, 0.0) and engine.odom_state == engine.state


def test_encoder_errors_are_fixed_and_the_radius_validated():
    from robodyn_ros.core import CoreError
    engine = TickEngine(RobotSpec(model='diff_drive', encoder_std=(0.1, 0.1)))
    with pytest.raises(CoreError, match='encoder_std cannot change'):
        engine.reconfigure(RobotSpec(model='diff_drive', method=engine.spec.method,
                                     encoder_std=(0.2, 0.2)))
    with pytest.raises(CoreError, match='footprint radius'):
        TickEngine(RobotSpec(model='unicycle', footprint_radius=-1.0))
    with pytest.raises(CoreError, match='encoder std'):
        TickEngine(RobotSpec(model='unicycle', encoder_std=(0.1,)))


def test_two_robots_of_a_fleet_driven_head_on_stop_at_their_footprints():
    from robodyn_ros.core import FleetEngine
    v, r = 0.5, 0.25
    fleet = FleetEngine({
        'a': RobotSpec(model='unicycle', cmd_vel_timeout=0.0, footprint_radius=r,
                       x0=(0.0, 0.0, 0.0)),
        'b': RobotSpec(model='unicycle', cmd_vel_timeout=0.0, footprint_radius=r,
                       x0=(2.0, 0.0, math.pi))})
    for name in fleet:
        fleet[name].offer_twist(v, 0.0, T0)
    for k in range(1, 200):
        results = fleet.tick(T0 + k * DT_NS)
    gap = results['b'].state[0] - results['a'].state[0]
    # Each closes v dt per tick while the next step keeps them 2 r apart; then both stop.
    assert 2 * r <= gap < 2 * r + 2 * v * DT
    assert results['a'].blocked and results['b'].blocked
    assert fleet['a'].counts.collisions > 100 and results['a'].twist == (0.0, 0.0, 0.0)
    # One backs away: allowed; the other may follow it no closer than the footprints.
    fleet['a'].offer_twist(-v, 0.0, T0 + 200 * DT_NS)
    for k in range(200, 260):
        results = fleet.tick(T0 + k * DT_NS)
    assert not results['a'].blocked
    assert results['b'].state[0] - results['a'].state[0] >= 2 * r
    # Without footprints they pass through each other.
    ghosts = FleetEngine({'a': RobotSpec(model='unicycle', cmd_vel_timeout=0.0),
                          'b': RobotSpec(model='unicycle', cmd_vel_timeout=0.0,
                                         x0=(2.0, 0.0, math.pi))})
    for name in ghosts:
        ghosts[name].offer_twist(v, 0.0, T0)
    for k in range(1, 200):
        results = ghosts.tick(T0 + k * DT_NS)
    assert results['a'].state[0] == pytest.approx(199 * v * DT, abs=1e-12)


def test_advance_is_tick_without_the_result():
    """
    ``advance`` (the replay's lean tick) leaves the engine as ``tick`` does, bit for bit.

    Two engines under the same commands, one ticked, one advanced: through twist limits,
    process and encoder noise, timeouts, a collision with the wall and sub-steps of another
    length, the returned odometry, input, odometry twist and timeout, and the counts, agree.
    """
    spec = RobotSpec(model='diff_drive', cmd_vel_timeout=0.3, footprint_radius=0.2,
                     x0=(0.1, 0.0, 0.0), noise_std=(1e-3, 1e-3, 1e-3), noise_seed=4,
                     encoder_std=(0.02, 0.03), encoder_seed=5)
    ticked, advanced = TickEngine(spec), TickEngine(spec)
    for engine in (ticked, advanced):
        engine.set_grid(wall_grid())
    rng = np.random.default_rng(2)
    collided = timed_out = 0
    for k in range(1, 400):
        t = T0 + k * DT_NS
        if k % 7 == 1 and k < 300:  # then silence: the hold times out
            v, w = rng.uniform(-0.2, 0.5), rng.uniform(-1.0, 1.0)
            assert ticked.offer_twist(v, w, t) == advanced.offer_twist(v, w, t)
        dt = DT if k % 5 else 0.013
        result = ticked.tick(t, dt)
        assert advanced.advance(t, dt) == (result.odom, result.u_applied, result.odom_twist,
                                           result.timed_out, result.state)
        collided += result.blocked
        timed_out += result.timed_out
    assert collided > 0 and timed_out > 0
    assert ticked.counts == advanced.counts and ticked.state == advanced.state


def test_the_odometry_integrates_over_the_step_taken():
    """A replay's sub-step (dt given) is the odometry's step too: a scale error scales it."""
    engine = TickEngine(RobotSpec(model='diff_drive', cmd_vel_timeout=0.0,
                                  encoder_scale=(0.1, 0.1)))
    engine.offer_twist(0.4, 0.0, T0)
    for k in range(1, 101):
        result = engine.tick(T0 + k * DT_NS, 0.013)
    assert result.state[0] == pytest.approx(100 * 0.4 * 0.013, rel=1e-12)
    assert result.odom[0] == pytest.approx(1.1 * result.state[0], rel=1e-12)
