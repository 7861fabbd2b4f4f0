"""
The per-tick Simulator, CommandHold and the command mapping.

Truths: rollout of the same sequence (the offline replay relies on the equality), a second
Simulator with the same seed (bit-identical), the closed-form arc, inverse wheel kinematics
and the steering rule phi = atan(w L / v) written out here.
"""

import math

import numpy as np
import pytest
from robodyn_ros.core import (
    CommandHold, InputLimits, integrator_names, MODELS, ProcessNoise, rollout, Simulator,
    twist_to_input, wheel_rates, wheel_speeds_to_input)

NAN = float('nan')


def command_sequence(m, n_steps, seed):
    """Random commands and irregular step sizes, as a node's timer would see them."""
    rng = np.random.default_rng(seed)
    return rng.uniform(-1.5, 1.5, size=(n_steps, m)), rng.uniform(0.005, 0.03, n_steps)


@pytest.mark.parametrize('name', sorted(MODELS))
def test_simulator_equals_rollout_bit_for_bit(name):
    model = MODELS[name]
    limits = InputLimits((-1.0, -0.7), (1.0, 0.7), (4.0, 3.0))
    std = tuple(0.01 * (i + 1) for i in range(model.n_states))
    controls, _ = command_sequence(model.n_inputs, 300, seed=1)
    x0 = np.linspace(0.1, 0.4, model.n_states)
    for method in integrator_names(model):
        sim = Simulator(name, method, None, limits, std, 9, x0)
        states = [sim.state] + [sim.step(u, 0.02).state for u in controls]
        expected = rollout(name, x0, controls, 0.02, None, method, limits,
                           ProcessNoise(std, seed=9))
        if method == 'exact':
            # Plain-float math.sin/cos against numpy's: the same bits where numpy's float64
            # sin and cos are libm's (as on x86-64 Linux); within rounding anywhere.
            np.testing.assert_allclose(np.array(states), expected, rtol=0, atol=1e-14)
        else:
            np.testing.assert_array_equal(np.array(states), expected)
        assert sim.ticks == 300


@pytest.mark.parametrize('name', sorted(MODELS))
def test_same_seed_same_commands_bit_identical(name):
    model = MODELS[name]
    controls, dts = command_sequence(model.n_inputs, 500, seed=2)
    std = (0.02,) * model.n_states
    runs = []
    for seed in (5, 5, 6):
        sim = Simulator(name, noise_std=std, noise_seed=seed,
                        limits=InputLimits.symmetric((0.75, 1.0), (2.0, 2.0)))
        runs.append(np.array([sim.step(u, dt).state for u, dt in zip(controls, dts)]))
    np.testing.assert_array_equal(runs[0], runs[1])
    assert np.all(runs[0][:, 0] != runs[2][:, 0])


def test_simulator_follows_closed_form_arc_at_irregular_ticks():
    sim = Simulator('unicycle', x0=(1.0, -2.0, 0.5))
    _, dts = command_sequence(2, 400, seed=3)
    for dt in dts:
        result = sim.step((0.5, 0.3), dt)
    t = float(np.sum(dts))
    th1 = 0.5 + 0.3 * t
    expected = (1.0 + 0.5 / 0.3 * (math.sin(th1) - math.sin(0.5)),
                -2.0 - 0.5 / 0.3 * (math.cos(th1) - math.cos(0.5)))
    assert math.hypot(result.state[0] - expected[0], result.state[1] - expected[1]) < 1e-12
    assert abs(math.remainder(result.state[2] - th1, 2 * math.pi)) < 1e-12
    assert result.u_applied.tolist() == [0.5, 0.3] and not result.clipped


def test_simulator_limits_and_reports_clipping():
    sim = Simulator('unicycle', limits=InputLimits.symmetric((0.75, 1.0), (1.0, NAN)))
    result = sim.step((2.0, -3.0), 0.1)
    assert result.u_applied.tolist() == [0.1, -1.0] and result.clipped
    assert sim.u_applied.tolist() == [0.1, -1.0]
    for _ in range(10):
        result = sim.step((2.0, -3.0), 0.1)
    assert result.u_applied.tolist() == [0.75, -1.0]


def test_live_changes_apply_at_next_step_and_bad_values_change_nothing():
    sim = Simulator('diff_drive', limits=InputLimits.symmetric((10.0, 10.0)))
    sim.step((5.0, 5.0), 0.1)
    before = (sim.state.tolist(), sim.limits, sim.params, sim.noise_std, sim.method)
    with pytest.raises(ValueError, match='lower bound .* above its upper bound'):
        sim.set_limits(InputLimits((1.0, 0.0), (0.0, 1.0), (NAN, NAN)))
    with pytest.raises(ValueError, match="'wheel_radius' must be positive"):
        sim.set_params({'wheel_radius': -0.1})
    with pytest.raises(ValueError, match='noise std'):
        sim.set_noise_std((0.1, -0.1, 0.0))
    with pytest.raises(ValueError, match='integrator'):
        sim.set_method('verlet')
    assert (sim.state.tolist(), sim.limits, sim.params, sim.noise_std, sim.method) == before

    sim.set_params({'wheel_radius': 0.05})
    sim.set_limits(InputLimits.symmetric((2.0, 2.0)))
    sim.set_method('rk4')
    x = sim.state
    result = sim.step((5.0, 5.0), 0.1)
    assert result.u_applied.tolist() == [2.0, 2.0]
    # v = r (w_r + w_l) / 2 = 0.05 * 2 m/s, straight ahead.
    assert result.state[0] - x[0] == pytest.approx(0.1 * 0.1 * math.cos(x[2]), abs=1e-15)
    assert sim.params == {'wheel_radius': 0.05, 'wheel_separation': 0.160}


def test_reset_and_heading_wrap_of_x0():
    sim = Simulator('unicycle', x0=(0.0, 0.0, 3 * math.pi / 2))
    assert sim.state[2] == pytest.approx(-math.pi / 2)
    sim.step((1.0, 0.0), 0.5)
    sim.reset((1.0, 2.0, 0.0))
    assert sim.state.tolist() == [1.0, 2.0, 0.0] and sim.ticks == 0
    assert sim.u_applied.tolist() == [0.0, 0.0]
    sim.reset()
    assert sim.state.tolist() == [0.0, 0.0, 0.0]


def test_failed_step_leaves_state_unchanged():
    sim = Simulator('double_integrator', x0=(0.0, 0.0, 1e308, 0.0))
    with pytest.raises(ValueError, match='non-finite state'):
        sim.step((1e308, 0.0), 10.0)
    assert sim.state.tolist() == [0.0, 0.0, 1e308, 0.0] and sim.ticks == 0
    with pytest.raises(ValueError, match='not finite'):
        sim.step((NAN, 0.0), 0.1)
    assert sim.ticks == 0


def test_refused_step_draws_no_noise():
    # An overflowing command is refused; the noise stream must be where it was, so the next
    # accepted step matches a run that never saw the bad command.
    kwargs = {'model_name': 'diff_drive', 'method': 'exact', 'noise_std': (0.01, 0.01, 0.02),
              'noise_seed': 11}
    clean, disturbed = Simulator(**kwargs), Simulator(**kwargs)
    with pytest.raises(ValueError, match='non-finite state'):
        disturbed.step((1e308, -1e308), 1e10)
    assert clean.step((2.0, 1.0), 0.02).state.tolist() == \
        disturbed.step((2.0, 1.0), 0.02).state.tolist()


def test_step_or_hold_falls_back_to_the_last_input_then_the_state():
    sim = Simulator('bicycle', method='exact')
    result, refusal = sim.step_or_hold((1.0, 0.1), 0.1)
    assert refusal is None and result.u_applied.tolist() == [1.0, 0.1]
    x1 = sim.state.tolist()
    # phi = 2 rad is outside the bicycle's (-pi/2, pi/2): the last input drives instead.
    result, refusal = sim.step_or_hold((1.0, 2.0), 0.1)
    assert isinstance(refusal, ValueError) and 'phi' in str(refusal)
    reference = Simulator('bicycle', method='exact', x0=x1)
    assert result.state.tolist() == reference.step((1.0, 0.1), 0.1).state.tolist()
    # Both refused (the last input overflows too): the state is held.
    dbl = Simulator('double_integrator', x0=(0.0, 0.0, 1e308, 0.0))
    dbl.set_u_applied((1e308, 0.0))
    result, refusal = dbl.step_or_hold((1e308, 0.0), 10.0)
    assert refusal is not None and result.state.tolist() == [0.0, 0.0, 1e308, 0.0]


def test_command_hold_refuses_non_finite_commands():
    hold = CommandHold(0.5)
    hold.accept((0.3, 0.1), 1.0)
    with pytest.raises(ValueError, match='not finite'):
        hold.accept((NAN, 0.1), 1.1)
    assert hold.current(1.2)[0].tolist() == [0.3, 0.1]


def test_command_hold_timeout_in_callers_clock():
    hold = CommandHold(0.5)
    assert hold.current(0.0)[0].tolist() == [0.0, 0.0] and not hold.current(0.0)[1]
    hold.accept((0.3, 0.1), 10.0)
    assert hold.current(10.5)[0].tolist() == [0.3, 0.1] and not hold.current(10.5)[1]
    u, timed_out = hold.current(10.5001)
    assert u.tolist() == [0.0, 0.0] and timed_out
    hold.accept((0.2, 0.0), 11.0)
    assert hold.current(11.1)[0].tolist() == [0.2, 0.0]
    forever = CommandHold(0.0)
    forever.accept((0.3, 0.1), 0.0)
    assert forever.current(1e9)[0].tolist() == [0.3, 0.1] and not forever.current(1e9)[1]


def test_command_hold_shift_keeps_the_commands_age():
    hold = CommandHold(0.5)
    hold.accept((0.3, 0.1), 10.0)
    hold.shift(-8.0)  # the clock jumped back 8 s: the command is still 0.4 s old at t = 2.4
    assert hold.current(2.4)[0].tolist() == [0.3, 0.1]
    assert hold.current(2.5001)[1]
    with pytest.raises(ValueError, match='finite'):
        hold.shift(NAN)
    assert hold.current(2.4)[0].tolist() == [0.3, 0.1]


def test_set_u_applied_is_where_the_next_rate_limit_starts():
    # |dv/dt| <= 1 m/s^2: from an applied 0.5 m/s, a 0.1 s step can reach 0.6 m/s, no more.
    sim = Simulator('unicycle', method='exact',
                    limits=InputLimits((NAN, NAN), (NAN, NAN), (1.0, NAN)))
    sim.set_u_applied((0.5, 0.0))
    assert sim.step((2.0, 0.0), 0.1).u_applied.tolist() == pytest.approx([0.6, 0.0])
    for bad in ((0.5,), (NAN, 0.0), 'ab'):
        with pytest.raises(ValueError):
            sim.set_u_applied(bad)
    assert sim.u_applied.tolist() == pytest.approx([0.6, 0.0])


def test_twist_to_input_per_model():
    p_dd = {'wheel_radius': 0.033, 'wheel_separation': 0.160}
    u = twist_to_input('unicycle', 0.5, 0.2, {}, None, None)
    assert u.tolist() == [0.5, 0.2]
    u = twist_to_input('diff_drive', 0.5, 0.2, p_dd, None, None)
    np.testing.assert_allclose(u, [(0.5 + 0.2 * 0.08) / 0.033, (0.5 - 0.2 * 0.08) / 0.033])
    # ... and the forward mapping returns the twist.
    assert 0.033 * (u[0] + u[1]) / 2 == pytest.approx(0.5)
    assert 0.033 * (u[0] - u[1]) / 0.160 == pytest.approx(0.2)
    p_bike = {'wheelbase': 0.33}
    u = twist_to_input('bicycle', 0.5, 0.2, p_bike, None, np.array([0.5, 0.1]))
    assert u.tolist() == [0.5, math.atan(0.2 * 0.33 / 0.5)]
    u = twist_to_input('bicycle', -0.5, 0.2, p_bike, None, None)
    assert -0.5 * math.tan(u[1]) / 0.33 == pytest.approx(0.2)  # reversing keeps the yaw rate
    u = twist_to_input('bicycle', 0.0, 0.2, p_bike, None, np.array([0.0, 0.1]))
    assert u.tolist() == [0.0, 0.1]  # v = 0 holds the previous angle
    u = twist_to_input('bicycle', 0.5, 0.3, p_bike, None, None, steering_input='angle')
    assert u.tolist() == [0.5, 0.3]
    u = twist_to_input('unicycle_dynamic', 0.7, 0.1, {}, np.array([0, 0, 0, 0.5]), None,
                       dt=0.1)
    np.testing.assert_allclose(u, [0.1, 2.0])
    sim = Simulator('unicycle_dynamic', limits=InputLimits((NAN, -1.0), (NAN, 1.0),
                                                           (NAN, NAN)))
    for _ in range(5):
        u = twist_to_input('unicycle_dynamic', 0.3, 0.0, {}, sim.state, None, dt=0.1)
        sim.step(u, 0.1)
    # Accelerate at the 1 m/s^2 bound for 0.3 s, then exactly reach 0.3 m/s.
    assert sim.state[3] == pytest.approx(0.3)
    u = twist_to_input('double_integrator', 1.0, 0.0, {}, np.array([0, 0, 0.0, 0.5]), None,
                       dt=0.5)
    np.testing.assert_allclose(u, [0.0, 1.0])  # along the current velocity direction


def test_wheel_speed_commands_and_joint_rates():
    p_dd = {'wheel_radius': 0.033, 'wheel_separation': 0.160}
    u = wheel_speeds_to_input('diff_drive', 3.0, 5.0, p_dd)  # [left, right]
    assert u.tolist() == [5.0, 3.0]  # (omega_r, omega_l)
    assert wheel_rates('diff_drive', None, u, p_dd) == (3.0, 5.0)
    left, right = wheel_rates('unicycle', None, (0.5, 0.2), p_dd)
    assert (left, right) == pytest.approx(((0.5 - 0.2 * 0.08) / 0.033,
                                           (0.5 + 0.2 * 0.08) / 0.033))
    assert wheel_rates('double_integrator', None, (1.0, 1.0), {}) == (0.0, 0.0)


def test_noise_is_one_draw_per_noisy_step_from_the_seeded_generator():
    # Independent truth: numpy's generator of the same seed drawing n normals per noisy step,
    # added as std * sqrt(dt) * draw (no motion under a zero input). Across the blocks the
    # Simulator draws at once, with the noise switched off (no draws) for a while.
    std, dt, seed = (0.1, 0.2, 0.01), 0.02, 11
    sim = Simulator('unicycle', noise_std=std, noise_seed=seed)
    rng = np.random.default_rng(seed)
    x = [0.0, 0.0, 0.0]
    for k in range(300):
        noisy = not 70 <= k < 85
        sim.set_noise_std(std if noisy else None)
        got = sim.step([0.0, 0.0], dt).state.tolist()
        if noisy:
            draw = rng.standard_normal(3).tolist()
            x = [xi + si * math.sqrt(dt) * di for xi, si, di in zip(x, std, draw)]
        assert [v.hex() for v in got] == [v.hex() for v in x], k
