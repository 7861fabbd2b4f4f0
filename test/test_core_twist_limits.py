"""
Twist limits before the mapping: diff_drive's linear.x / angular.z acceleration bounds.

The truth is the ramp written by hand: under a step command v_cmd from rest, the k-th applied
forward speed is v_k = min(v_cmd, k a dt) (and likewise for the yaw rate), read back from the
applied wheel speeds with the forward kinematics v = r (w_r + w_l) / 2, w = r (w_r - w_l) / L
written here, not taken from the core.
"""

import math

import pytest
from robodyn_ros.core import (
    InputLimits, limited_twist_to_input, Simulator, TwistLimits, validate_limits)
from robodyn_ros.node.config import build_config
from robodyn_ros.node.params import defaults

R, SEP = 0.033, 0.160  # [m] TurtleBot3 burger
P = {'wheel_radius': R, 'wheel_separation': SEP}
DT = 0.02  # [s], 50 Hz


def body_twist(u):
    """(v [m/s], omega [rad/s]) of applied wheel speeds u = (w_r, w_l) [rad/s]."""
    return R * (u[0] + u[1]) / 2.0, R * (u[0] - u[1]) / SEP


def run(twist_limits, commands, input_limits=None):
    """Drive a diff_drive Simulator tick by tick; return [(v, omega, twist_clipped)]."""
    sim = Simulator('diff_drive', None, P, input_limits)
    out = []
    for lin, ang in commands:
        u, clipped = limited_twist_to_input('diff_drive', lin, ang, sim.params, sim.state,
                                            sim.u_applied, twist_limits=twist_limits, dt=DT)
        result = sim.step(u, DT)
        out.append((*body_twist(result.u_applied), clipped or result.clipped))
    return out


def test_step_ramps_at_the_acceleration_bounds_then_holds():
    a, alpha, v_cmd, w_cmd = 0.5, 2.0, 0.22, 1.0  # [m/s^2], [rad/s^2], [m/s], [rad/s]
    ticks = run(TwistLimits(linear_rate=a, angular_rate=alpha), [(v_cmd, w_cmd)] * 40)
    for k, (v, w, clipped) in enumerate(ticks, start=1):
        assert v == pytest.approx(min(v_cmd, k * a * DT), abs=1e-12)
        assert w == pytest.approx(min(w_cmd, k * alpha * DT), abs=1e-12)
        # Limited until both reach the command: v at k = 22 (0.22 / 0.01), omega at k = 25.
        assert clipped == (k < 25)


def test_stop_decelerates_at_the_bound():
    a, v_cmd = 1.0, 0.2
    ticks = run(TwistLimits(linear_rate=a), [(v_cmd, 0.0)] * 20 + [(0.0, 0.0)] * 20)
    for k, (v, w, _) in enumerate(ticks[20:], start=1):
        assert v == pytest.approx(max(0.0, v_cmd - k * a * DT), abs=1e-12)
        assert w == 0.0


def test_velocity_bound_after_the_acceleration_bound():
    a, v_max = 2.0, 0.1
    ticks = run(TwistLimits(-v_max, v_max, linear_rate=a), [(-1.0, 0.0)] * 10)
    for k, (v, _, _) in enumerate(ticks, start=1):
        assert v == pytest.approx(max(-v_max, -k * a * DT), abs=1e-12)


def test_ramp_continues_from_what_the_wheel_limits_applied():
    """A wheel bound that cut the last step is the previous twist the ramp starts from."""
    a, w_max = 1.0, 2.0  # [m/s^2], [rad/s]: v <= r w_max = 0.066 m/s
    wheel_limits = validate_limits('diff_drive', InputLimits.symmetric((w_max, w_max)))
    ticks = run(TwistLimits(linear_rate=a), [(0.5, 0.0)] * 10 + [(-0.5, 0.0)],
                input_limits=wheel_limits)
    assert ticks[9][0] == pytest.approx(R * w_max, abs=1e-12)
    assert ticks[10][0] == pytest.approx(R * w_max - a * DT, abs=1e-12)


def test_apply_without_previous_twist_is_the_velocity_bounds_only():
    limits = TwistLimits(-0.2, 0.2, -1.0, 1.0, 0.5, 0.5)
    assert limits.apply(0.5, -3.0) == (0.2, -1.0, True)
    assert limits.apply(0.5, 0.0, (0.1, 0.0), 0.02) == (pytest.approx(0.11), 0.0, True)
    assert limits.apply(0.1, 0.0, (0.1, 0.0), 0.02) == (0.1, 0.0, False)
    assert not TwistLimits().has_rate and TwistLimits(angular_rate=1.0).has_rate


def config(**overrides):
    values = defaults()
    values.update({k.replace('__', '.'): v for k, v in overrides.items()})
    return build_config(values)


def test_only_diff_drive_gets_the_twist_acceleration_bounds():
    accel = {'linear__x__max_acceleration': 0.5, 'angular__z__max_acceleration': 2.0}
    clip = config(model='diff_drive', **accel).robot.twist_limits
    assert (clip.linear_rate, clip.angular_rate) == (0.5, 2.0)
    for model in ('unicycle', 'bicycle', 'unicycle_dynamic'):
        clip = config(model=model, **accel).robot.twist_limits
        assert math.isnan(clip.linear_rate) and math.isnan(clip.angular_rate), model
    assert not config(model='diff_drive').robot.twist_limits.has_rate
