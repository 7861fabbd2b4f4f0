"""
``TickEngine.run`` (the offline replay's batch of steps) against the engine ticked step by step.

The truth is the engine itself: two engines built from the same spec get the same schedule of
commands (twists, inputs, Ackermann commands, stamped ones that go stale, refused ones,
resets, teleports, silences the hold times out in) through the same feed rule; one is
advanced step by step (``advance``, which ``tick`` is with a result), the other is run through
the steps in one or several ``run`` calls. Every row (odometry, state, applied input, the
odometry's twist, timed out) must be equal bit for bit, and so must the engines afterwards:
counts, epoch, state, applied input and the next noise draws.
"""

import math

import numpy as np
import pytest
from robodyn_ros.core import get_model, InputLimits, model_names, OccupancyGrid, RobotSpec, \
    TickEngine, TwistLimits
from robodyn_ros.core.commands import twist_mapping_is_constant, twist_to_input
from robodyn_ros.core.engine import NEVER, RunError

T0 = 1_000_000_000_000  # [ns]
DT_NS = 20_000_000
DT = 0.02


def wall_grid():
    """Cells with x >= 1.0 m occupied (0.05 m cells over [0, 2] x [-1, 1] m)."""
    occ = np.zeros((40, 40), dtype=bool)
    occ[:, 20:] = True
    return OccupancyGrid(occ, 0.05, (0.0, -1.0, 0.0))


def schedule(seed, n_steps, kind, m=2):
    """
    Return (step times [ns], step lengths [s], command events) for ``n_steps`` steps.

    Mostly the 50 Hz grid, some sub-steps of other lengths. Events (receive time, what, args):
    commands about every third step with gaps the 0.3 s timeout expires in, stamped commands
    some of them stale, non-finite ones, resets and teleports, several commands in one step.
    """
    rng = np.random.default_rng(seed)
    times, dts = [], []
    t = T0
    for k in range(n_steps):
        if k % 11 == 5:  # a sub-step of another length
            step = int(rng.integers(3_000_000, 15_000_000))
        else:
            step = DT_NS
        t += step
        times.append(t)
        dts.append(DT if step == DT_NS else step * 1e-9)
    events = []
    quiet = set(range(int(0.3 * n_steps), int(0.3 * n_steps) + 40))  # > 0.3 s of silence
    for k in range(n_steps):
        if k in quiet:
            continue
        receive = times[k] - int(rng.integers(0, DT_NS))  # taken by the step at times[k]
        draw = rng.uniform(-1.0, 1.0, size=2)
        if kind == 'twist':
            values = (0.3 + 0.2 * draw[0], 1.2 * draw[1])
        elif kind == 'ackermann':
            values = (0.3 + 0.2 * draw[0], 0.5 * draw[1])
        else:
            values = tuple(float(v) for v in 5.0 * draw[:m])
        if k % 3 == 0:
            stamp = 0
            if k % 9 == 3:  # stamped: fresh, or older than the timeout (stale, refused)
                stamp = receive - (int(0.5e9) if k % 18 == 3 else int(0.05e9))
            events.append((receive, kind, values, stamp))
        if k % 3 == 0 and k % 7 == 0:  # two commands in one step; the second wins
            events.append((receive + 1, kind, tuple(0.5 * v for v in values), 0))
        if k % 97 == 50:
            events.append((receive, kind, (math.nan, 0.1)[:len(values)], 0))  # refused
        if k % 131 == 70:
            events.append((receive, 'reset', (), 0))
        if k % 173 == 100:
            events.append((receive, 'teleport', (0.2, -0.1, 0.3), 0))
    events.sort(key=lambda event: event[0])
    return times, dts, events


def feeder(engine, events):
    """Return feed(t): offer the events received up to t at t; the next receive time."""
    position = [0]

    def feed(t_ns):
        j = position[0]
        while j < len(events) and events[j][0] <= t_ns:
            _, what, values, stamp = events[j]
            if what == 'twist':
                engine.offer_twist(*values, t_ns, stamp)
            elif what == 'ackermann':
                engine.offer_ackermann(*values, t_ns, stamp)
            elif what == 'input':
                engine.offer_input(values, t_ns, stamp)
            elif what == 'reset':
                engine.reset()
            else:
                engine.teleport(*values)
            j += 1
        position[0] = j
        return events[j][0] if j < len(events) else NEVER
    return feed


def stepped(engine, times, dts, feed):
    """Advance step by step as ``run`` is specified to: the feed before each step's time."""
    rows = []
    next_ns = feed(times[0] - 1) if times else NEVER
    for t_ns, dt in zip(times, dts):
        if next_ns <= t_ns:
            next_ns = feed(t_ns)
        rows.append(engine.advance(t_ns, dt))
    return rows, next_ns


def batched(engine, times, dts, feed, cuts):
    """Run the steps in ``run`` calls cut at ``cuts``; return them and the feed's last answer."""
    answer = [feed(times[0] - 1) if times else NEVER]  # the next receive time, as the feed says

    def told(t_ns):
        answer[0] = feed(t_ns)
        return answer[0]
    parts = []
    for lo, hi in zip([0, *cuts], [*cuts, len(times)]):
        parts.append(engine.run(times[lo:hi], dts[lo:hi], told, answer[0]))
    return parts, answer[0]


def bits(rows):
    """Return an array's bytes, so -0.0 and 0.0 differ, as do two NaNs' payloads."""
    return np.ascontiguousarray(np.asarray(rows, dtype=float)).tobytes()


CASES = {
    'diff_drive twist, no limits': (RobotSpec(model='diff_drive', cmd_vel_timeout=0.3),
                                    'twist'),
    'diff_drive twist, rate limits, noise, encoder noise': (RobotSpec(
        model='diff_drive', cmd_vel_timeout=0.3,
        twist_limits=TwistLimits(linear_upper=0.4, linear_lower=-0.4, linear_rate=1.0,
                                 angular_rate=3.0),
        limits=InputLimits.symmetric((12.0, 12.0), (40.0, 40.0)),
        noise_std=(1e-3, 1e-3, 2e-3), noise_seed=7, encoder_std=(0.02, 0.03),
        encoder_seed=5), 'twist'),
    'diff_drive twist, velocity bounds only': (RobotSpec(
        model='diff_drive', cmd_vel_timeout=0.3,
        twist_limits=TwistLimits(linear_upper=0.35, linear_lower=-0.1)), 'twist'),
    'diff_drive input, input bounds': (RobotSpec(
        model='diff_drive', cmd_vel_timeout=0.3,
        limits=InputLimits.symmetric((4.0, 4.0))), 'input'),
    'unicycle input, rate limits (a held input ramps)': (RobotSpec(
        model='unicycle', cmd_vel_timeout=0.3,
        limits=InputLimits.symmetric((3.0, 3.0), (20.0, 20.0))), 'input'),
    'unicycle input, noise': (RobotSpec(model='unicycle', cmd_vel_timeout=0.3,
                                        noise_std=(1e-3, 1e-3, 1e-3), noise_seed=3),
                              'input'),
    'bicycle yaw-rate twist (the mapping reads the last input)': (RobotSpec(
        model='bicycle', cmd_vel_timeout=0.3,
        limits=InputLimits(rate=(2.0, 1.5))), 'twist'),
    'bicycle angle twist': (RobotSpec(model='bicycle', cmd_vel_timeout=0.3,
                                      steering_input='angle'), 'twist'),
    'bicycle input (steering angles beyond the domain are refused)': (RobotSpec(
        model='bicycle', cmd_vel_timeout=0.3), 'input'),
    'bicycle Ackermann': (RobotSpec(model='bicycle', cmd_vel_timeout=0.3), 'ackermann'),
    'unicycle_dynamic twist (the mapping reads the speed)': (RobotSpec(
        model='unicycle_dynamic', cmd_vel_timeout=0.3,
        limits=InputLimits.symmetric((2.0, 1.0))), 'twist'),
    'double_integrator twist, rk4': (RobotSpec(model='double_integrator', method='rk4',
                                               cmd_vel_timeout=0.3), 'twist'),
    'unicycle twist, no timeout': (RobotSpec(model='unicycle', cmd_vel_timeout=0.0),
                                   'twist'),
}


@pytest.mark.parametrize('name', sorted(CASES))
def test_run_is_advance_step_by_step(name):
    """
    One ``run`` and ``run`` in pieces give ``advance``'s rows and engine, bit for bit.

    The schedule has timeouts (a silence longer than the timeout), stale and fresh stamps,
    non-finite commands, resets, teleports, sub-steps; the test also checks that they
    happened (the counts), so that it cannot pass on a schedule that exercised nothing.
    """
    spec, kind = CASES[name]
    times, dts, events = schedule(11, 700, kind)
    one, whole, pieces = TickEngine(spec), TickEngine(spec), TickEngine(spec)
    rows, next_one = stepped(one, times, dts, feeder(one, events))
    for engine, cuts in ((whole, []), (pieces, [1, 2, 150, 151, 333, 699])):
        parts, next_ns = batched(engine, times, dts, feeder(engine, events), cuts)
        assert next_ns == next_one
        assert bits([r[0] for r in rows]) == bits(np.vstack([p.odom for p in parts]))
        assert bits([r[1] for r in rows]) == bits(np.vstack([p.u_applied for p in parts]))
        assert bits([r[2] for r in rows]) == bits(np.vstack([p.odom_twist for p in parts]))
        assert [r[3] for r in rows] == np.concatenate([p.timed_out for p in parts]).tolist()
        assert bits([r[4] for r in rows]) == bits(np.vstack([p.state for p in parts]))
        assert engine.counts == one.counts
        assert (engine.epoch, engine.state, engine.u_applied, engine.odom_state,
                engine.map_to_odom) == (one.epoch, one.state, one.u_applied,
                                        one.odom_state, one.map_to_odom)
    counts = one.counts
    assert counts.rejected >= 1 and one.epoch >= 2
    if spec.cmd_vel_timeout > 0.0:
        assert counts.timeouts >= 1 and counts.stale >= 1
        assert 0 < sum(r[3] for r in rows) < len(rows)
    if spec.twist_limits is not None or spec.limits is not None:
        assert counts.limited_ticks >= 1
    # The noise streams and the hold go on alike: one more command and tick each.
    for engine in (one, whole, pieces):
        engine.offer_input((0.1, 0.2), times[-1] + DT_NS) if kind == 'input' else \
            engine.offer_twist(0.1, 0.2, times[-1] + DT_NS)
    after = [engine.tick(times[-1] + DT_NS) for engine in (one, whole, pieces)]
    assert after[0] == after[1] == after[2]


def test_run_with_a_footprint_gates_every_step():
    """With a footprint and a wall, ``run`` stops at the wall where the steps do, bit for bit."""
    spec = RobotSpec(model='diff_drive', cmd_vel_timeout=0.0, footprint_radius=0.2,
                     x0=(0.1, 0.0, 0.0), noise_std=(1e-4, 1e-4, 1e-4), noise_seed=1)
    times = [T0 + k * DT_NS for k in range(1, 301)]
    dts = [DT] * len(times)
    events = [(T0, 'twist', (0.5, 0.0), 0)]
    one, batch = TickEngine(spec), TickEngine(spec)
    for engine in (one, batch):
        engine.set_grid(wall_grid())
    rows, _ = stepped(one, times, dts, feeder(one, events))
    (part,), _ = batched(batch, times, dts, feeder(batch, events), [])
    assert bits([r[4] for r in rows]) == bits(part.state)
    assert bits([r[2] for r in rows]) == bits(part.odom_twist)
    assert one.counts == batch.counts and one.counts.collisions > 100
    # The disc stops short of the wall: its edge within one step of x = 1 m.
    assert 1.0 - 0.5 * DT - 1e-3 <= part.state[-1, 0] + 0.2 <= 1.0


def test_run_of_no_steps_and_its_error():
    """No steps: empty rows, the feed not called; a failing step names its time."""
    engine = TickEngine(RobotSpec(model='unicycle'))
    empty = engine.run([], [], None, NEVER)
    assert empty.state.shape == (0, 3) and empty.u_applied.shape == (0, 2)
    assert empty.odom_twist.shape == (0, 3) and empty.timed_out.shape == (0,)

    def bad_feed(t_ns):
        engine.reset([math.nan, 0.0, 0.0])  # an invalid state: the core refuses it
        return NEVER
    with pytest.raises(RunError) as err:
        engine.run([T0, T0 + DT_NS], [DT, DT], bad_feed, T0 + DT_NS)
    assert err.value.t_ns == T0 + DT_NS and 'not finite' in str(err.value)
    assert engine.counts.steps == 1


@pytest.mark.parametrize('model', model_names())
@pytest.mark.parametrize('steering', ['yaw_rate', 'angle'])
def test_the_mapping_is_constant_exactly_where_it_says(model, steering):
    """
    ``twist_mapping_is_constant`` is true exactly where the mapping ignores the state.

    True where random states, last inputs and dts never change the mapped input, false where
    some do (there ``run`` would be wrong to map a held twist once). Every registered model
    (its own declaration, ``Model.twist_reads``, decides), so a new one is checked too.
    """
    rng = np.random.default_rng(5)
    n = get_model(model).n_states
    p = {'wheelbase': 0.3} if model == 'bicycle' else dict(get_model(model).param_defaults)
    if model == 'diff_drive':
        p = {'wheel_radius': 0.033, 'wheel_separation': 0.16}
    changed = False
    for v, w in ((0.4, 0.3), (0.0, 0.3), (-0.2, -1.0)):
        reference = twist_to_input(model, v, w, p, np.zeros(n), np.zeros(2),
                                   steering_input=steering, dt=0.02)
        for _ in range(20):
            u = twist_to_input(model, v, w, p, rng.uniform(-1, 1, n), rng.uniform(-1, 1, 2),
                               steering_input=steering, dt=rng.uniform(0.001, 0.1))
            changed |= not np.array_equal(u, reference)
    assert twist_mapping_is_constant(model, steering) == (not changed)


def test_all_nan_twist_limits_limit_nothing():
    """
    Twist limits all NaN (the node's default parameters) tick as no limits, bit for bit.

    The engine drops them (``TwistLimits.active``), so the test also checks ``active``: any
    one field set makes them active.
    """
    assert not TwistLimits().active
    for name in ('linear_lower', 'angular_upper', 'linear_rate', 'angular_rate'):
        value = -1.0 if name.endswith('lower') else 1.0
        assert TwistLimits(**{name: value}).active
    rng = np.random.default_rng(3)
    for model in ('unicycle', 'diff_drive', 'bicycle', 'unicycle_dynamic'):
        nan_limits = TickEngine(RobotSpec(model=model, twist_limits=TwistLimits(),
                                          cmd_vel_timeout=0.2))
        none = TickEngine(RobotSpec(model=model, cmd_vel_timeout=0.2))
        for k in range(1, 200):
            t = T0 + k * DT_NS
            if k % 4 == 1 and k < 150:
                v, w = rng.uniform(-1.0, 1.0, size=2)
                assert nan_limits.offer_twist(v, w, t) == none.offer_twist(v, w, t)
            assert nan_limits.tick(t) == none.tick(t)
        assert nan_limits.counts == none.counts and none.counts.timeouts == 1
