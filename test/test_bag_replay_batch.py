"""
K bags replayed as K rows of one batch (``bag.replay.replay_many``), each with its own verdict.

The truth for each row is its recording replayed alone (``replay``, which the golden bags and
test_bag_replay_steps pin to the node's engine bit for bit): each row agrees with it to 1e-12 m
per metre travelled (and rad per radian turned), with every count the same, while the rows have
their own clocks, rates, jitter, gaps, repeated stamps, lengths (a row masked once it ends),
models, noise and timeouts. A held twist follows its arc in closed form. A bag that cannot replay
is refused in its place, the others replayed; a fleet bag's robots that stop each other replay
inside the batch as on their own, to the closed-form head-on stop.
"""

from dataclasses import replace
import math

from closed_forms import arc
import numpy as np
import pytest
from robodyn_ros.bag.errors import ReplayError
from robodyn_ros.bag.recording import AT_TICK, Recording
from robodyn_ros.bag.replay import Member, replay, replay_fleet, replay_many
from robodyn_ros.core import RobotSpec, TwistLimits

T0 = 1_000_000_000_000  # [ns]


def twist_recording(seed, n, t0, dt_ns, *, x0=(0.0, 0.0, 0.0), kind='twist'):
    """Return a recording of n jittered ticks (a gap, a repeated stamp) and commands between."""
    rng = np.random.default_rng(seed)
    gaps = (dt_ns * rng.uniform(0.8, 1.2, n)).astype(np.int64)
    gaps[n // 3] = 7 * dt_ns  # a gap, stepped in sub-steps
    gaps[n // 2] = 0  # a repeated stamp
    odom_ns = t0 + np.concatenate([[0], np.cumsum(gaps)]).astype(np.int64)
    receive = np.sort(rng.integers(odom_ns[0] - dt_ns, odom_ns[-1], n // 4))
    receive = receive[(receive < odom_ns[n // 5]) | (receive > odom_ns[n // 5 + 20])]  # timeout
    values = np.column_stack([rng.uniform(-0.5, 0.8, len(receive)),
                              rng.uniform(-1.5, 1.5, len(receive))])
    accept = np.where(np.arange(len(receive)) % 5 == 0, receive - 400_000_000, AT_TICK)
    pose = np.zeros((n + 1, 3))
    pose[0] = x0
    return Recording(command_topic='/cmd_vel', command_kind=kind, command_ns=receive,
                     command=values, accept_ns=accept.astype(np.int64), odom_topic='/odom',
                     odom_ns=odom_ns, odom_pose=pose, odom_twist=np.zeros((n + 1, 2)))


def travelled(result):
    """Return (metres, radians) the replay alone went: the scale of the 1e-12 bound."""
    steps = np.diff(np.vstack([result.recorded_pose[:1], result.pose]), axis=0)
    return (float(np.hypot(steps[:, 0], steps[:, 1]).sum()),
            float(np.abs(steps[:, 2]).sum()))


def batch():
    """Return the batch's members: their own rates, clocks, lengths, models and rules."""
    limits = TwistLimits(linear_lower=-0.6, linear_upper=0.6, angular_lower=-1.2,
                         angular_upper=1.2, linear_rate=2.0)
    return [
        (Member(twist_recording(1, 400, T0, 20_000_000),
                RobotSpec(model='diff_drive', cmd_vel_timeout=0.3))),
        (Member(twist_recording(2, 90, 7 * T0 + 3, 10_000_000),
                RobotSpec(model='diff_drive', cmd_vel_timeout=0.3, publish_rate=100.0,
                          twist_limits=limits))),
        (Member(twist_recording(3, 300, 5, 20_000_000),
                RobotSpec(model='unicycle', cmd_vel_timeout=0.5, noise_std=(1e-3, 1e-3, 1e-3),
                          noise_seed=4, x0=(1.0, -2.0, 0.3)))),
        (Member(twist_recording(4, 25, T0, 20_000_000, x0=(0.5, 0.5, 1.0)),
                RobotSpec(model='diff_drive', cmd_vel_timeout=0.0))),
        (Member(twist_recording(5, 200, 2 * T0, 20_000_000),
                RobotSpec(model='bicycle', cmd_vel_timeout=0.4))),
    ]


@pytest.mark.parametrize('start', ['bag', 'config'])
def test_each_row_of_a_batch_is_its_bag_replayed_alone(start):
    # From the bag, a row with process noise needs the applied input to align its stream.
    members = [member for member in batch() if start == 'config' or not member.spec.noisy]
    together = replay_many(members, start=start)
    assert len(together) == len(members)
    for member, got in zip(members, together):
        alone = replay(member.rec, member.spec, start=start)
        assert got.t_ns.tolist() == alone.t_ns.tolist()  # its own ticks, its own end
        metres, radians = travelled(alone)
        assert metres > 0.1 and radians > 0.1  # every row moved and turned
        for rows in ('state', 'truth'):
            a, b = getattr(got, rows), getattr(alone, rows)
            assert np.hypot(*(a[:, :2] - b[:, :2]).T).max() <= 1e-12 * metres
            assert np.abs(a[:, 2] - b[:, 2]).max() <= 1e-12 * radians
        assert np.abs(got.u_applied - alone.u_applied).max() <= 1e-12
        assert np.abs(got.twist - alone.twist).max() <= 1e-12
        assert np.abs(got.change - alone.change).max() <= 1e-12
        for name in ('timeouts', 'resets', 'applied_commands', 'timed_out_ticks', 'collisions',
                     'spacing'):
            assert getattr(got, name) == getattr(alone, name), name
    # What the batch exercised: timeouts, sub-steps across a gap, rows of different lengths.
    assert sum(r.timeouts for r in together) >= 2
    assert all(r.spacing.steps > len(r.t_ns) for r in together)
    assert len({len(r.t_ns) for r in together}) == len(together)


def test_a_held_twist_follows_its_arc_on_every_row():
    v, w = 0.4, 0.7
    members = []
    for k, (n, dt_ns) in enumerate(((500, 20_000_000), (120, 10_000_000), (50, 50_000_000))):
        odom_ns = T0 * (k + 1) + dt_ns * np.arange(n + 1, dtype=np.int64)
        rec = Recording(command_topic='/cmd_vel', command_kind='twist',
                        command_ns=odom_ns[:1], command=np.array([[v, w]]),
                        accept_ns=np.array([AT_TICK], dtype=np.int64), odom_topic='/odom',
                        odom_ns=odom_ns, odom_pose=np.zeros((n + 1, 3)),
                        odom_twist=np.zeros((n + 1, 2)))
        members.append(Member(rec, RobotSpec(model='unicycle', cmd_vel_timeout=0.0,
                                             publish_rate=1e9 / dt_ns)))
    for member, result in zip(members, replay_many(members)):
        duration = (member.rec.odom_ns[-1] - member.rec.odom_ns[0]) * 1e-9
        x, y, yaw = arc((0.0, 0.0, 0.0), v, w, duration)
        pose = result.pose[-1].tolist()
        assert pose[:2] == pytest.approx([x, y], abs=1e-12 * (1 + v * duration))
        assert math.remainder(pose[2] - yaw, 2 * math.pi) == pytest.approx(
            0.0, abs=1e-12 * (1 + w * duration))


def test_a_bag_that_cannot_replay_is_refused_in_its_place():
    good = batch()[:2]
    wheels = Member(twist_recording(6, 50, T0, 20_000_000, kind='wheels'),
                    RobotSpec(model='unicycle'))
    late = twist_recording(7, 50, T0, 20_000_000)
    late = replace(late, command_ns=late.command_ns + 10 ** 12)  # all after the last tick
    none_applied = Member(late, RobotSpec(model='diff_drive'))
    out = replay_many([good[0], wheels, good[1], none_applied])
    assert isinstance(out[1], ReplayError) and 'drive only model diff_drive' in str(out[1])
    assert isinstance(out[3], ReplayError) and 'was applied' in str(out[3])
    for member, got in zip(good, (out[0], out[2])):
        alone = replay(member.rec, member.spec)
        assert np.abs(got.state - alone.state).max() <= 1e-12 * travelled(alone)[0]
    with pytest.raises(ReplayError, match='drive only model diff_drive'):
        replay(wheels.rec, wheels.spec)


def test_a_fleet_bag_in_the_batch_stops_its_robots_as_on_its_own():
    # Two unicycles 2 m apart driving at V towards each other (test_bag_fleet_stop's scene):
    # M = 93 steps taken, the rest refused for both.
    radius, v, dt_ns, n, m = 0.25, 0.4, 20_000_000, 150, 93
    odom_ns = T0 + dt_ns * np.arange(n + 1, dtype=np.int64)
    fleet = {}
    for name, x0, yaw in (('a', -1.0, 0.0), ('b', 1.0, math.pi)):
        pose = np.zeros((n + 1, 3))
        pose[0] = (x0, 0.0, yaw)
        rec = Recording(command_topic='/cmd_vel', command_kind='twist',
                        command_ns=odom_ns[:1] - 1, command=np.array([[v, 0.0]]),
                        accept_ns=np.array([AT_TICK], dtype=np.int64), odom_topic='/odom',
                        odom_ns=odom_ns, odom_pose=pose, odom_twist=np.zeros((n + 1, 2)))
        fleet[name] = Member(rec, RobotSpec(model='unicycle', cmd_vel_timeout=0.0,
                                            footprint_radius=radius))
    other = batch()[0]
    out = replay_many([other, fleet, fleet['a']])
    alone = replay_fleet(fleet)
    for name in fleet:
        assert out[1][name].collisions == alone[name].collisions == n - m
        assert out[1][name].state.tolist() == alone[name].state.tolist()
    gap = out[1]['b'].state[-1, 0] - out[1]['a'].state[-1, 0]
    assert 2 * radius <= gap < 2 * radius + 2 * v * dt_ns * 1e-9
    # The same robot as a row of its own drives through: nothing stops it.
    assert out[2].collisions == 0
    assert out[2].state[-1, 0] == pytest.approx(-1.0 + v * n * dt_ns * 1e-9, abs=1e-12)
    assert np.abs(out[0].state - replay(other.rec, other.spec).state).max() <= 1e-12


def test_a_step_that_fails_in_a_batch_fails_only_its_bag():
    # A teleport to a NaN pose (a reset epoch with a bad initialpose) cannot be followed: that
    # bag's replay fails at the tick, named; the other rows of the batch replay as alone.
    good = batch()[0]
    bad = twist_recording(8, 100, T0, 20_000_000)
    at = len(bad.command_ns) // 2
    epoch = np.where(np.arange(len(bad.command_ns)) < at, 0.0, 1.0)
    bad = replace(bad, epoch=epoch, initialpose_ns=bad.command_ns[at:at + 1],
                  initialpose=np.array([[math.nan, 0.0, 0.0]]))
    out = replay_many([good, Member(bad, RobotSpec(model='diff_drive'))])
    assert isinstance(out[1], ReplayError) and str(out[1]).startswith('tick at t=')
    alone = replay(good.rec, good.spec)
    assert np.abs(out[0].state - alone.state).max() <= 1e-12 * travelled(alone)[0]
