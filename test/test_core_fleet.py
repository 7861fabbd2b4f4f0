"""
The fleet in-process: N robots ticked as rows of shared groups equal N single TickEngines.

The reference is each robot's twin, a ``TickEngine`` in a group of its own, fed the same
commands at the same stamps. Every discrete field of every tick (clipped, timed out, refusal,
fresh, epoch, blocked) is equal and every float within 1e-12 of the twin's per unit of its
magnitude (``close``: metres and radians), over a mixed fleet that exercises what each robot
keeps to itself: model parameters, input and twist limits, timeouts, stale stamps, steering
input, seeded noise, refusals of commands outside the model's domain or overflowing the state,
resets and teleports.
"""

import math
import random

from closed_forms import arc
import pytest
from robodyn_ros.core import (
    CoreError, default_integrator, FleetEngine, InputLimits, RobotSpec, TickEngine, TwistLimits)

T0 = 1_000_000_000_000  # [ns] an arbitrary clock origin
DT_NS = 20_000_000  # 50 Hz


def tick_ns(k):
    """Stamp [ns] of tick k."""
    return T0 + k * DT_NS


def mixed_specs():
    """Return name -> RobotSpec: several robots per (model, method) group, all different."""
    specs = {}
    for i in range(4):
        specs[f'dd{i}'] = RobotSpec(
            model='diff_drive', params={'wheel_radius': 0.03 + 0.005 * i},
            noise_std=(0.01 * i, 0.02, 0.005 * i) if i else None, noise_seed=100 + i,
            cmd_vel_timeout=0.1 + 0.1 * i, x0=(i, -i, 0.3 * i),
            limits=InputLimits.symmetric((8.0 + i, 9.0), (40.0, None)) if i % 2 else None,
            twist_limits=TwistLimits(linear_upper=0.3, linear_rate=2.0) if i == 3 else None)
    for i in range(3):
        specs[f'car{i}'] = RobotSpec(
            model='bicycle', params={'wheelbase': 0.25 + 0.05 * i},
            steering_input='angle' if i == 2 else 'yaw_rate',
            noise_std=(0.01, 0.01, 0.01), noise_seed=7 + i, cmd_vel_timeout=0.3,
            limits=InputLimits(upper=(1.0, 0.5), lower=(-1.0, -0.5), rate=(None, 3.0)))
    for i, method in enumerate(('rk4', 'rk4', 'euler', 'midpoint')):
        specs[f'uni{i}'] = RobotSpec(model='unicycle', method=method, cmd_vel_timeout=0.25,
                                     noise_std=(0.0, 0.03, 0.01), noise_seed=i)
    specs['car_rk'] = RobotSpec(model='bicycle', method='rk4', noise_std=(0.02, 0.0, 0.01),
                                noise_seed=3)
    specs['dyn0'] = RobotSpec(model='unicycle_dynamic', method='rk4',
                              noise_std=(0.0, 0.0, 0.01, 0.02), noise_seed=5,
                              limits=InputLimits.symmetric((2.0, 1.5)))
    specs['dyn1'] = RobotSpec(model='unicycle_dynamic', method='rk4', x0=(1.0, 1.0, 3.0, 0.2))
    specs['dyn2'] = RobotSpec(model='unicycle_dynamic', noise_std=(0.01, 0.0, 0.0, 0.01),
                              noise_seed=6)  # the model's default method
    specs['di0'] = RobotSpec(model='double_integrator', method='euler',
                             noise_std=(0.01, 0.01, 0.0, 0.0), noise_seed=9)
    return specs


def bits(values):
    """Return the exact bits of a sequence of floats."""
    return [float(v).hex() for v in values]


TOL = 1e-12
"""A fleet robot's floats agree with its twin's to this, per unit of their magnitude."""


def close(a, b):
    """Whether two float sequences agree to TOL times (1 + their largest magnitude)."""
    a, b = list(map(float, a)), list(map(float, b))
    scale = 1.0 + max([abs(v) for v in a + b] or [0.0])
    return len(a) == len(b) and all(abs(x - y) <= TOL * scale for x, y in zip(a, b))


class Agreed:
    """Discrete fields compared exactly, float sequences to ``close``."""

    def __init__(self, discrete, floats):
        """Keep both parts."""
        self.discrete, self.floats = discrete, floats

    def __eq__(self, other):
        """Equal discrete fields, close floats."""
        return self.discrete == other.discrete and all(
            close(a, b) for a, b in zip(self.floats, other.floats))

    def __repr__(self):
        """Show both parts."""
        return f'Agreed({self.discrete}, {self.floats})'


def fingerprint(result):
    """Return a TickResult's discrete fields exactly, its floats to ``close``."""
    return Agreed((result.clipped, result.timed_out,
                   None if result.refusal is None else str(result.refusal),
                   result.fresh, result.epoch, result.blocked),
                  (result.state, result.u_applied, result.twist, result.odom,
                   result.odom_twist, result.map_to_odom))


def offer(rng, name, engine, k):
    """Offer a random command (or none) to the robot at tick k; the same for both twins."""
    now = tick_ns(k)
    roll = rng.random()
    if roll < 0.45 or (k // 30) % 3 == 2:  # every third spell of 30 ticks silent: timeouts
        return
    if roll < 0.75:
        engine.offer_twist(rng.uniform(-1.5, 1.5), rng.uniform(-2.5, 2.5), now)
    elif roll < 0.80:  # stamped: fresh, or older than every timeout (stale)
        age = rng.choice((0, DT_NS, 60 * DT_NS))
        engine.offer_twist(rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0), now, now - age)
    elif roll < 0.85 and name.startswith('dd'):
        engine.offer_wheel_speeds(rng.uniform(-10, 10), rng.uniform(-10, 10), now)
    elif roll < 0.90:
        model = engine.model
        if model.name == 'bicycle':  # a steering angle outside (-pi/2, pi/2): refused
            engine.offer_input((0.5, rng.choice((0.2, 1.7, -2.0))), now)
        else:
            engine.offer_input([rng.uniform(-2, 2) for _ in range(model.n_inputs)], now)
    elif roll < 0.92:  # overflows the state: refused, the last input drives instead
        engine.offer_input([1e308] * engine.model.n_inputs, now)
    elif roll < 0.94:
        engine.offer_twist(math.nan, 0.0, now)
    elif roll < 0.96:
        engine.teleport(rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-4, 4))
    elif roll < 0.97:
        engine.reset()
    else:
        engine.offer_twist(rng.uniform(-0.5, 0.5), 0.0, now)


def drive(specs, ticks, seed=1):
    """Drive a fleet and each robot's single twin with the same commands; return both."""
    fleet = FleetEngine(specs)
    singles = {name: TickEngine(spec) for name, spec in specs.items()}
    fleet_out = {name: [] for name in specs}
    single_out = {name: [] for name in specs}
    rng_fleet, rng_single = random.Random(seed), random.Random(seed)
    for k in range(1, ticks + 1):
        for name in specs:
            offer(rng_fleet, name, fleet[name], k)
            offer(rng_single, name, singles[name], k)
        for name, result in fleet.tick(tick_ns(k)).items():
            fleet_out[name].append(fingerprint(result))
        for name, engine in singles.items():
            single_out[name].append(fingerprint(engine.tick(tick_ns(k))))
    return fleet, singles, fleet_out, single_out


def test_a_mixed_fleet_ticks_as_single_engines_including_noise():
    specs = mixed_specs()
    fleet, singles, fleet_out, single_out = drive(specs, 400)
    for name in specs:
        assert fleet_out[name] == single_out[name], name
        assert vars(fleet[name].counts) == vars(singles[name].counts), name
    # The run exercised what it claims: refusals, timeouts, clipping, stale stamps and noise.
    refused = sum(r.discrete[2] is not None for out in fleet_out.values() for r in out)
    counts = [fleet[name].counts for name in specs]
    assert refused > 20
    assert sum(c.timeouts for c in counts) > 20
    assert sum(c.limited_ticks for c in counts) > 20
    assert sum(c.stale for c in counts) > 5
    texts = [r.discrete[2] for out in fleet_out.values() for r in out if r.discrete[2]]
    assert any('outside the open interval' in r.discrete[2] for r in fleet_out['car_rk']
               if r.discrete[2])
    assert any('non-finite' in text for text in texts)


def test_noise_is_per_robot_and_seeded():
    # Two robots alike but for the seed drift apart; alone, each draws what it draws in the
    # fleet (the previous test), so the fleet did not share or reorder the streams.
    spec = RobotSpec(model='diff_drive', noise_std=(0.05, 0.05, 0.05), noise_seed=1)
    specs = {'a': spec, 'b': RobotSpec(**{**vars(spec), 'noise_seed': 2}), 'c': spec}
    fleet = FleetEngine(specs)
    for k in range(1, 51):
        for name in specs:
            fleet[name].offer_twist(0.2, 0.1, tick_ns(k))
        out = fleet.tick(tick_ns(k))
    assert out['a'].state == out['c'].state
    assert out['a'].state != out['b'].state
    clean = arc((0.0, 0.0, 0.0), 0.2, 0.1, 50 * 0.02)
    assert out['a'].state != pytest.approx(clean, abs=1e-6)


def test_robots_sharing_model_and_method_are_rows_of_one_group():
    specs = mixed_specs()
    fleet = FleetEngine(specs)
    shapes = sorted((fleet[names[0]].group.model.name, fleet[names[0]].group.method,
                     fleet[names[0]].group.stepper.x.shape) for _, names in fleet.groups())
    assert shapes == sorted([
        ('diff_drive', 'exact', (4, 3)), ('bicycle', 'exact', (3, 3)),
        ('unicycle', 'rk4', (2, 3)), ('unicycle', 'euler', (1, 3)),
        ('unicycle', 'midpoint', (1, 3)), ('bicycle', 'rk4', (1, 3)),
        ('unicycle_dynamic', 'rk4', (2, 4)),
        ('unicycle_dynamic', default_integrator('unicycle_dynamic'), (1, 4)),
        ('double_integrator', 'euler', (1, 4))])
    assert fleet.groups()[0] == (('diff_drive', 'exact'), ['dd0', 'dd1', 'dd2', 'dd3'])
    for _, names in fleet.groups():
        group = fleet[names[0]].group
        assert [fleet[name].row for name in names] == list(range(len(names)))
        assert all(fleet[name].group is group for name in names)


def test_a_large_batch_of_one_model_matches_single_engines():
    # 200 diff-drive robots with per-robot geometry in one batch, against the closed form too.
    specs = {f'r{i}': RobotSpec(model='diff_drive', cmd_vel_timeout=0.0,
                                params={'wheel_separation': 0.1 + 0.001 * i},
                                x0=(0.1 * i, 0.0, 0.0)) for i in range(200)}
    fleet = FleetEngine(specs)
    singles = {name: TickEngine(spec) for name, spec in specs.items()}
    for i, name in enumerate(specs):
        fleet[name].offer_twist(0.2, 0.01 * (i - 100), tick_ns(1))
        singles[name].offer_twist(0.2, 0.01 * (i - 100), tick_ns(1))
    for k in range(1, 101):
        out = fleet.tick(tick_ns(k))
        for name, engine in singles.items():
            assert fingerprint(out[name]) == fingerprint(engine.tick(tick_ns(k)))
    for i, name in enumerate(specs):
        pose = arc((0.1 * i, 0.0, 0.0), 0.2, 0.01 * (i - 100), 100 * 0.02)
        assert out[name].state == pytest.approx(pose, abs=1e-9)


def test_robots_added_and_removed_between_ticks_leave_the_others_undisturbed():
    spec = RobotSpec(model='unicycle', cmd_vel_timeout=0.0, noise_std=(0.01, 0.01, 0.01),
                     noise_seed=4)
    fleet = FleetEngine({'a': spec})
    alone = TickEngine(spec)
    fleet['a'].offer_twist(0.5, 0.2, tick_ns(1))
    alone.offer_twist(0.5, 0.2, tick_ns(1))
    out = {}
    for k in range(1, 101):
        if k == 30:
            fleet.add('b', RobotSpec(model='unicycle', x0=(2.0, 3.0, 1.0)))
            fleet['b'].offer_twist(1.0, 0.0, tick_ns(k))
        if k == 31:  # the new robot's first tick moved it from its initial pose
            assert out['b'].state == pytest.approx(
                [2.0 + 0.02 * math.cos(1.0), 3.0 + 0.02 * math.sin(1.0), 1.0], abs=1e-15)
        if k == 60:
            fleet.remove('b')
        out = fleet.tick(tick_ns(k))
        assert fingerprint(out['a']) == fingerprint(alone.tick(tick_ns(k)))
        assert set(out) == ({'a', 'b'} if 30 <= k < 60 else {'a'})


def test_membership_errors_name_the_robot_and_change_nothing():
    fleet = FleetEngine({'a': RobotSpec(model='unicycle')})
    with pytest.raises(CoreError, match="'a' is already"):
        fleet.add('a', RobotSpec(model='unicycle'))
    with pytest.raises(CoreError, match="no robot 'zz'"):
        fleet.remove('zz')
    with pytest.raises(CoreError, match='unknown model'):
        fleet.add('b', RobotSpec(model='tank'))
    assert fleet.names == ['a'] and len(fleet) == 1 and 'b' not in fleet


def test_reset_puts_every_robot_back_at_rest():
    specs = {'a': RobotSpec(model='unicycle', x0=(1.0, 2.0, 0.5)),
             'b': RobotSpec(model='bicycle')}
    fleet = FleetEngine(specs)
    for k in range(1, 11):
        for name in specs:
            fleet[name].offer_twist(0.5, 0.3, tick_ns(k))
        fleet.tick(tick_ns(k))
    fleet.reset()
    out = fleet.tick(tick_ns(11))
    assert out['a'].state == [1.0, 2.0, 0.5] and out['b'].state == [0.0, 0.0, 0.0]
    assert out['a'].u_applied == [0.0, 0.0] and out['a'].epoch == 1


def test_rows_of_one_group_keep_their_own_timeouts_resets_and_clipping():
    # One group of eight diff_drive robots: r2's command times out mid-run while the others
    # are still commanded, r5 is reset once, r1 and r3 have input limits that clip (and r6
    # twist limits), the rest none. Each agrees with its single twin.
    specs = {f'r{i}': RobotSpec(
        model='diff_drive', cmd_vel_timeout=0.2 if i == 2 else 0.0,
        limits=InputLimits.symmetric((6.0, 6.0), (30.0, 30.0)) if i in (1, 3) else None,
        twist_limits=TwistLimits(angular_upper=0.4, linear_rate=1.0) if i == 6 else None,
        noise_std=(0.01, 0.01, 0.02) if i == 4 else None, noise_seed=i, x0=(i, 0.0, 0.1 * i))
        for i in range(8)}
    fleet = FleetEngine(specs)
    assert len(fleet['r0'].group) == 8
    singles = {name: TickEngine(spec) for name, spec in specs.items()}
    outs = []
    for k in range(1, 101):
        for engines in (fleet, singles):
            for i, name in enumerate(specs):
                if k == 1 or (k % 7 == 0 and name != 'r2'):
                    engines[name].offer_twist(0.3 + 0.05 * i, 0.8 - 0.1 * i, tick_ns(k))
            if k == 50:
                engines['r5'].reset()
        got = fleet.tick(tick_ns(k))
        want = {name: e.tick(tick_ns(k)) for name, e in singles.items()}
        for name in specs:
            assert fingerprint(got[name]) == fingerprint(want[name]), (k, name)
        outs.append(got)
    # What the run claims to exercise happened, on those robots only.
    assert [r['r2'].timed_out for r in outs].index(True) == 11  # 0.2 s after tick 1, + 1 tick
    assert not any(r[name].timed_out for r in outs for name in specs if name != 'r2')
    assert [r['r5'].epoch for r in outs][48:51] == [0, 1, 1]
    clipped = {name for r in outs for name in specs if r[name].clipped}
    assert clipped == {'r1', 'r3', 'r6'}


def engine_view(engine):
    """Return what a caller reads of an engine: floats to ``close``, the rest exactly."""
    return Agreed((engine.timed_out, engine.fresh, engine.epoch, vars(engine.counts),
                   engine.params),
                  (engine.state, engine.u_applied, engine.odom_state, engine.map_to_odom))


def test_an_engine_on_a_row_is_its_robot_through_configure_reset_teleport_and_remove():
    # A group of 30 noisy diff_drives: r7 is driven, reconfigured, reset, teleported and
    # finally removed (its noise stream mid-block, after 39 of 64 steps' draws, moved with its
    # row into a group of its own); its twin, a TickEngine alone, gets the same calls. After
    # every call and every tick both read the same, and the others tick on as their twins.
    spec = RobotSpec(model='diff_drive', cmd_vel_timeout=0.3, noise_std=(0.01, 0.02, 0.01))
    specs = {f'r{i}': RobotSpec(**{**vars(spec), 'x0': (0.1 * i, 0.0, 0.0), 'noise_seed': i})
             for i in range(30)}
    fleet = FleetEngine(specs)
    twins = {name: TickEngine(s) for name, s in specs.items()}
    r7, twin = fleet['r7'], twins['r7']
    faster = RobotSpec(**{**vars(specs['r7']), 'params': {'wheel_radius': 0.05},
                          'cmd_vel_timeout': 0.1,
                          'limits': InputLimits.symmetric((7.0, 7.0), (20.0, 20.0)),
                          'twist_limits': TwistLimits(angular_upper=0.5)})
    calls = {3: lambda e, k: e.offer_twist(0.4, 0.9, tick_ns(k)),
             9: lambda e, k: e.reconfigure(faster),
             10: lambda e, k: e.offer_twist(0.6, -1.2, tick_ns(k)),
             18: lambda e, k: e.teleport(1.0, -2.0, 2.5),
             19: lambda e, k: e.offer_input((3.0, -4.0), tick_ns(k)),
             24: lambda e, k: e.shift_clock(5 * DT_NS),
             30: lambda e, k: e.reset(),
             31: lambda e, k: e.offer_wheel_speeds(2.0, 5.0, tick_ns(k)),
             33: lambda e, k: e.offer_twist(math.inf, 0.0, tick_ns(k)),
             34: lambda e, k: e.offer_twist(0.2, 0.3, tick_ns(k), tick_ns(k) - 60 * DT_NS)}
    for k in range(1, 51):
        if k == 40:
            assert fleet.remove('r7') is r7
            assert len(r7.group) == 1 and r7.fleet is None
        for engine in (r7, twin):
            if k in calls:
                calls[k](engine, k)
        assert engine_view(r7) == engine_view(twin), k
        for name in (n for n in specs if n != 'r7'):
            if k % 5 == 1:
                fleet[name].offer_twist(0.1, 0.2, tick_ns(k))
                twins[name].offer_twist(0.1, 0.2, tick_ns(k))
        out = fleet.tick(tick_ns(k))
        if k < 40:
            assert r7.group is fleet['r0'].group, k  # a row of the fleet's group
            got = out['r7']
        else:
            assert 'r7' not in out
            got = r7.tick(tick_ns(k))
        assert fingerprint(got) == fingerprint(twin.tick(tick_ns(k))), k
        assert engine_view(r7) == engine_view(twin), k
        for name in (n for n in specs if n != 'r7'):
            assert fingerprint(out[name]) == fingerprint(twins[name].tick(tick_ns(k))), k
    assert twin.counts.timeouts >= 2 and twin.counts.limited_ticks > 0
    assert twin.counts.stale == 1 and twin.counts.rejected == 2 and twin.epoch == 2


def test_a_robot_placed_given_a_footprint_or_a_wrong_input_stays_its_twin():
    # Placed in the map (map -> odom moves), given a footprint, or offered an input of the
    # wrong length (refused), a robot stays a row of its group; every tick equals its twin's.
    specs = {f'r{i}': RobotSpec(model='unicycle', cmd_vel_timeout=0.0, x0=(i, 0.0, 0.0))
             for i in range(26)}
    fleet = FleetEngine(specs)
    twins = {name: TickEngine(s) for name, s in specs.items()}
    round_ = RobotSpec(**{**vars(specs['r1']), 'footprint_radius': 0.2})
    steps = {2: ('r0', lambda e, k: e.place_in_map(3.0, 1.0, 0.5)),
             6: ('r0', lambda e, k: e.reset()),
             8: ('r1', lambda e, k: e.reconfigure(round_)),
             12: ('r1', lambda e, k: e.reconfigure(specs['r1'])),
             14: ('r2', lambda e, k: e.offer_input((1.0, 0.5, 2.0), tick_ns(k))),
             18: ('r2', lambda e, k: e.offer_twist(0.3, 0.1, tick_ns(k)))}
    for k in range(1, 25):
        for name in specs:
            if k == 1:
                fleet[name].offer_twist(0.5, 0.2, tick_ns(k))
                twins[name].offer_twist(0.5, 0.2, tick_ns(k))
        if k in steps:
            name, call = steps[k]
            assert call(fleet[name], k) == call(twins[name], k)
        out = fleet.tick(tick_ns(k))
        for name in specs:
            assert fingerprint(out[name]) == fingerprint(twins[name].tick(tick_ns(k))), (k, name)
            assert engine_view(fleet[name]) == engine_view(twins[name]), (k, name)
        assert len({id(fleet[name].group) for name in specs}) == 1
    assert fleet['r0'].epoch == 2 and fleet['r1'].counts.steps == 24


def test_a_fleet_tick_as_arrays_is_its_robots_results_in_the_fleets_order():
    # FleetTick.rows / column (what the node publishes from) against each robot's
    # TickResult: robots on rows, a robot with a footprint (robot by robot), a refused step,
    # in the order set by reorder.
    specs = {f'r{i}': RobotSpec(model='diff_drive', cmd_vel_timeout=0.0, x0=(i, 0.0, 0.1 * i))
             for i in range(24)}
    specs['disc'] = RobotSpec(model='unicycle', footprint_radius=0.1, x0=(0.0, 5.0, 0.0))
    specs['car'] = RobotSpec(model='bicycle')
    fleet = FleetEngine(specs)
    order = list(reversed(list(specs)))
    fleet.reorder(order)
    for i, name in enumerate(specs):
        fleet[name].offer_twist(0.1 * i, 0.3, tick_ns(1))
    fleet['r3'].offer_input((1e308, 1e308), tick_ns(1))  # overflows: refused, held
    for k in (1, 2):
        out = fleet.tick(tick_ns(k))
        assert list(out) == order
        assert set(out.flagged) == {'r3'}
        assert out['r3'].refusal is not None
        for field, width in (('state', 3), ('odom', 3), ('twist', 3), ('odom_twist', 3),
                             ('u_applied', 2)):
            table = out.rows(field, width)
            want = [list(getattr(out[name], field))[:width] for name in order]
            assert [bits(row) for row in table.tolist()] == [bits(row) for row in want]
        for field in ('fresh', 'epoch', 'clipped', 'timed_out'):
            assert out.column(field).tolist() == [getattr(out[name], field) for name in order]
        assert out.column('fresh').any() == (k == 1)
    with pytest.raises(CoreError, match='every robot'):
        fleet.reorder(order[1:])
    other = FleetEngine()
    with pytest.raises(CoreError, match='another fleet'):
        other.insert('x', fleet['r0'])


def test_a_removed_robot_takes_its_counts_off_the_rows_unread():
    # A robot removed after ticks whose counts nobody read keeps every one of them (steps,
    # limited ticks, a clipped command), as its twin alone counts them.
    spec = RobotSpec(model='unicycle', cmd_vel_timeout=0.0,
                     twist_limits=TwistLimits(linear_upper=0.3))
    specs = {f'r{i}': RobotSpec(**{**vars(spec), 'x0': (float(i), 0.0, 0.0)}) for i in range(8)}
    fleet = FleetEngine(specs)
    twin = TickEngine(specs['r3'])
    fleet['r3'].offer_twist(0.5, 0.2, tick_ns(0))  # clipped to 0.3 m/s on every tick
    twin.offer_twist(0.5, 0.2, tick_ns(0))
    for k in range(1, 11):
        fleet.tick(tick_ns(k))
        twin.tick(tick_ns(k))
        assert fleet['r3'].group is fleet['r0'].group
    removed = fleet.remove('r3')
    assert (removed.counts.steps, removed.counts.limited_ticks, removed.counts.clipped) == \
        (10, 10, 1)
    assert removed.counts == twin.counts
    assert removed.state == twin.state
