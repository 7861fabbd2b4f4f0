"""
Validation gaps of issue 9, without DDS.

Velocity bounds that exclude zero, names, magnitudes, quaternions of any finite scale, and
refusals that print integers as integers on one line.

Independent truths: a robot given no command must not move, so every velocity bound must
contain 0; (0, 0, s, s) is a quarter turn about z for any s > 0 (atan2(2 s^2, 0) = pi/2);
the refusal texts are written out here.
"""

import math

import pytest
from rcl_interfaces.msg import ParameterType
from rclpy.exceptions import InvalidParameterTypeException
from rclpy.parameter import Parameter
from robodyn_ros.core.errors import CoreError
from robodyn_ros.core.frames import quaternion_to_yaw
from robodyn_ros.core.limits import InputLimits, TwistLimits, validate_limits
from robodyn_ros.core.simulator import Simulator
from robodyn_ros.node.config import build_config
from robodyn_ros.node.params import (check_value, defaults, ParamError, rclpy_refusal, SPECS,
                                     wrong_type)

NAN = float('nan')


def config(**changes):
    """Build a config from the defaults plus changes (dots written as __)."""
    values = defaults()
    values.update({k.replace('__', '.'): v for k, v in changes.items()})
    return build_config(values)


def refusal(**changes):
    """Return the one-line refusal of a config with these changes."""
    with pytest.raises(ParamError) as err:
        config(**changes)
    text = str(err.value)
    assert '\n' not in text and 'allowed' in text, text
    return text


# --- velocity bounds contain zero ------------------------------------------------------------

@pytest.mark.parametrize('model', ['unicycle', 'diff_drive', 'bicycle', 'unicycle_dynamic'])
@pytest.mark.parametrize('base', ['linear__x', 'angular__z'])
@pytest.mark.parametrize('maximum', [NAN, 1.0])
def test_positive_min_velocity_is_refused(model, base, maximum):
    for minimum in (0.1, 1e308):
        if minimum > maximum:
            continue  # refused as min > max too; the zero rule is what is tested here
        text = refusal(model=model, **{f'{base}__min_velocity': minimum,
                                       f'{base}__max_velocity': maximum})
        assert f"'{base.replace('__', '.')}.min_velocity'" in text
        assert 'contain 0' in text


@pytest.mark.parametrize('base', ['linear__x', 'angular__z'])
def test_bounds_touching_zero_are_allowed(base):
    cfg = config(model='unicycle', **{f'{base}__min_velocity': 0.0,
                                      f'{base}__max_velocity': 0.5})
    index = 0 if base == 'linear__x' else 1
    assert cfg.robot.limits.lower[index] == 0.0 and cfg.robot.limits.upper[index] == 0.5


def test_core_refuses_bounds_excluding_zero():
    with pytest.raises(CoreError, match="'v'.*exclude 0"):
        validate_limits('unicycle', InputLimits((0.2, NAN), (1.0, NAN), (NAN, NAN)))
    with pytest.raises(CoreError, match="'omega'.*exclude 0"):
        validate_limits('unicycle', InputLimits((NAN, -2.0), (NAN, -1.0), (NAN, NAN)))
    with pytest.raises(CoreError, match='exclude 0'):
        Simulator('unicycle', limits=InputLimits((0.2, NAN), (NAN, NAN), (NAN, NAN)))
    with pytest.raises(CoreError, match='linear.x bounds .* exclude 0'):
        TwistLimits(linear_lower=0.1)
    with pytest.raises(CoreError, match='angular.z bounds .* exclude 0'):
        TwistLimits(angular_upper=-0.1)
    validate_limits('unicycle', InputLimits((0.0, -1.0), (1.0, 0.0), (NAN, NAN)))


def test_a_robot_with_zero_bounds_at_rest_stays_at_rest():
    # The accepted extreme, min = max = 0: no command and a zero input leave the robot still.
    cfg = config(model='unicycle', linear__x__min_velocity=0.0, linear__x__max_velocity=1e-9)
    sim = Simulator('unicycle', limits=cfg.robot.limits)
    for _ in range(100):
        sim.step([0.0, 0.0], 0.02)
    assert list(sim.state) == [0.0, 0.0, 0.0]


# --- names and magnitudes --------------------------------------------------------------------

@pytest.mark.parametrize('name', ['odom_frame_id', 'base_frame_id', 'tf_frame_prefix',
                                  'left_wheel_joint_name', 'right_wheel_joint_name'])
@pytest.mark.parametrize('value', ['with space', 'new\nline', 'x' * 5000, 'tab\t', 'é'])
def test_names_with_bad_characters_or_lengths_are_refused(name, value):
    text = refusal(**{name: value})
    assert repr(name) in text
    assert len(text) < 300  # a 5000-character value is shortened in the message


def test_joint_names_must_be_non_empty_and_distinct():
    assert "'left_wheel_joint_name'" in refusal(left_wheel_joint_name='')
    assert 'two different names' in refusal(left_wheel_joint_name='j', right_wheel_joint_name='j')
    cfg = config(left_wheel_joint_name='robot1/left.wheel-joint')
    assert cfg.joint_names == ('robot1/left.wheel-joint', 'wheel_right_joint')


@pytest.mark.parametrize('name, value', [('initial_pose__x', 1e308), ('initial_pose__y', -1e8),
                                         ('initial_pose__yaw', 1e308)])
def test_initial_pose_magnitudes_are_bounded(name, value):
    assert repr(name.replace('__', '.')) in refusal(**{name: value})
    config(initial_pose__x=1e7, initial_pose__y=-1e7, initial_pose__yaw=-math.pi)


# --- quaternions of any finite scale ---------------------------------------------------------

@pytest.mark.parametrize('scale', [1e200, 1e-200, 1.7e308, 5e-324, 1.0, 0.5, 2.0 ** 244,
                                   2.0 ** -244, 2.0 ** 246, 2.0 ** -246, 2.0 ** 251,
                                   2.0 ** -251])
def test_unnormalised_quarter_turn_at_any_scale(scale):
    assert quaternion_to_yaw(0.0, 0.0, scale, scale) == pytest.approx(math.pi / 2, abs=1e-15)
    assert quaternion_to_yaw(0.0, 0.0, -scale, scale) == pytest.approx(-math.pi / 2, abs=1e-15)


@pytest.mark.parametrize('q', [(0.0, 0.0, 0.0, 0.0), (0.0, 0.0, math.inf, 1.0),
                               (0.0, 0.0, NAN, 1.0)])
def test_zero_or_non_finite_quaternions_are_refused(q):
    with pytest.raises(ValueError):
        quaternion_to_yaw(*q)


def test_ordinary_quaternions_keep_their_exact_heading():
    # No scaling in the ordinary range: the same bits as the formula without it.
    for q in [(0.0, 0.0, 0.2, 0.97), (0.1, -0.2, 0.3, 0.9), (0.0, 0.0, 3e-40, 1.0)]:
        x, y, z, w = q
        assert quaternion_to_yaw(*q) == math.atan2(2.0 * (w * z + x * y),
                                                   w * w + x * x - y * y - z * z)


# --- refusal texts ---------------------------------------------------------------------------

@pytest.mark.parametrize('name, value, text', [
    ('noise_seed', -1, "parameter 'noise_seed': -1 is out of range; allowed: "
                       '[0, 4611686018427387904]'),
    ('step_count', 0, "parameter 'step_count': 0 is out of range; allowed: [1, 1000000]"),
    ('tick_thread_priority', 100, "parameter 'tick_thread_priority': 100 is out of range; "
                                  'allowed: [0, 99]'),
])
def test_integers_are_printed_as_integers(name, value, text):
    with pytest.raises(ParamError) as err:
        check_value(SPECS[name], value)
    assert str(err.value) == text


def test_type_refusals_say_an_integer():
    assert str(wrong_type('noise_seed', ParameterType.PARAMETER_INTEGER, 1.5)) == \
        "parameter 'noise_seed': 1.5 has the wrong type; allowed: an integer"
    assert str(wrong_type('publish_rate', ParameterType.PARAMETER_DOUBLE, 'fast')) == \
        "parameter 'publish_rate': 'fast' has the wrong type; allowed: a number"


def test_rclpy_type_refusal_becomes_one_line():
    exc = InvalidParameterTypeException(Parameter('use_sim_time', value=1), 'BOOL')
    assert str(rclpy_refusal(exc)) == \
        "parameter 'use_sim_time': 1 has the wrong type; allowed: true or false"
