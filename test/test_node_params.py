"""
The sim_node parameter table and message conversion, without DDS.

Checks the table's shape (one row per name, descriptors), the validation rules named in
issue 3 (each refusal names the parameter and what is allowed), the mapping of the DDC-style
limit names onto each model's inputs, frame composition, and the quaternion conversion
against its closed form.
"""

import math

import pytest
from rcl_interfaces.msg import ParameterType
from robodyn_ros.core.frames import quaternion_to_yaw, yaw_to_quaternion
from robodyn_ros.node.config import build_config, compose_frame
from robodyn_ros.node.params import defaults, ParamError, PARAMETERS, SPECS

NAN = float('nan')


def config(**changes):
    """Build a config from the defaults plus changes (dots written as __)."""
    values = defaults()
    values.update({k.replace('__', '.'): v for k, v in changes.items()})
    return build_config(values)


def test_table_has_each_name_once_with_descriptors():
    names = [s.name for s in PARAMETERS]
    assert len(names) == len(set(names))
    required = {'model', 'integrator', 'publish_rate', 'wheel_separation', 'wheel_radius',
                'wheelbase', 'max_steering_angle', 'cmd_vel_timeout', 'initial_pose.x',
                'initial_pose.y', 'initial_pose.yaw', 'process_noise_std', 'noise_seed',
                'pose_covariance_diagonal', 'twist_covariance_diagonal', 'odom_frame_id',
                'base_frame_id', 'enable_odom_tf', 'publish_pose', 'publish_joint_states',
                'cmd_vel_stamped', 'steering_input', 'publish_clock', 'real_time_factor',
                'linear.x.max_velocity', 'angular.z.max_velocity'}
    assert required <= set(names)
    for spec in PARAMETERS:
        desc = spec.descriptor()
        assert desc.description and desc.type == spec.type_
    rate = SPECS['publish_rate'].descriptor()
    assert rate.read_only and rate.floating_point_range[0].to_value == 1000.0
    assert SPECS['noise_seed'].descriptor().integer_range
    assert SPECS['model'].read_only and not SPECS['linear.x.max_velocity'].read_only
    assert SPECS['process_noise_std'].type_ == ParameterType.PARAMETER_DOUBLE_ARRAY


def test_defaults_build():
    cfg = config()
    assert (cfg.robot.model, cfg.robot.method, cfg.robot.dt) == ('diff_drive', 'exact', 1.0 / 50.0)
    assert cfg.robot.params == {'wheel_radius': 0.033, 'wheel_separation': 0.160}
    assert cfg.robot.cmd_vel_timeout == 0.5
    assert (cfg.robot.odom_frame_id, cfg.robot.base_frame_id) == ('odom', 'base_link')
    assert not cfg.robot.limits.active
    # auto: the exact zero-order-hold step, which every model the node offers has.
    assert config(model='unicycle_dynamic').robot.method == 'exact'


@pytest.mark.parametrize('changes, name', [
    ({'model': 'tricycle'}, 'model'),
    ({'integrator': 'rk45', 'model': 'unicycle'}, 'integrator'),  # adaptive: core only
    ({'wheel_radius': -0.1}, 'wheel_radius'),
    ({'publish_rate': 0.0}, 'publish_rate'),
    ({'publish_rate': 1500.0}, 'publish_rate'),
    ({'linear__x__max_velocity': 1.0, 'linear__x__min_velocity': 1.5}, 'linear.x.min_velocity'),
    ({'angular__z__max_velocity': -1.0}, 'angular.z.max_velocity'),
    ({'wheel__max_acceleration': 0.0}, 'wheel.max_acceleration'),
    ({'max_steering_angle': 1.6}, 'max_steering_angle'),
    ({'cmd_vel_timeout': -0.5}, 'cmd_vel_timeout'),
    ({'steering_input': 'wheel'}, 'steering_input'),
    ({'process_noise_std': [0.1]}, 'process_noise_std'),
    ({'pose_covariance_diagonal': [0.0] * 5}, 'pose_covariance_diagonal'),
    ({'twist_covariance_diagonal': [0.0] * 5 + [NAN]}, 'twist_covariance_diagonal'),
    ({'initial_pose__x': math.inf}, 'initial_pose.x'),
    ({'base_frame_id': 'odom'}, 'odom_frame_id'),
])
def test_invalid_values_name_the_parameter(changes, name):
    with pytest.raises(ParamError) as err:
        config(**changes)
    assert repr(name) in str(err.value) and 'allowed' in str(err.value)
    assert '\n' not in str(err.value)


def test_limits_map_onto_each_model():
    cfg = config(model='unicycle', linear__x__max_velocity=0.75, angular__z__max_velocity=1.0,
                 linear__x__max_acceleration=2.0)
    assert cfg.robot.limits.lower == (-0.75, -1.0) and cfg.robot.limits.upper == (0.75, 1.0)
    assert cfg.robot.limits.rate[0] == 2.0 and math.isnan(cfg.robot.limits.rate[1])
    cfg = config(model='diff_drive', wheel__max_velocity=10.0, linear__x__max_velocity=0.2)
    assert cfg.robot.limits.upper == (10.0, 10.0) and cfg.robot.limits.lower == (-10.0, -10.0)
    assert cfg.robot.twist_limits.apply(0.5, 0.0) == (0.2, 0.0, True)
    assert cfg.robot.twist_limits.apply(-0.5, 3.0) == (-0.2, 3.0, True)
    cfg = config(model='bicycle', max_steering_angle=0.4, max_steering_rate=1.0,
                 linear__x__max_velocity=3.0, linear__x__min_velocity=-1.0)
    assert cfg.robot.limits.lower == (-1.0, -0.4) and cfg.robot.limits.upper == (3.0, 0.4)
    assert math.isnan(cfg.robot.limits.rate[0]) and cfg.robot.limits.rate[1] == 1.0
    cfg = config(model='unicycle_dynamic', linear__x__max_acceleration=1.5,
                 linear__x__max_velocity=0.5, angular__z__max_velocity=2.0)
    assert cfg.robot.limits.lower == (-2.0, -1.5) and cfg.robot.limits.upper == (2.0, 1.5)
    assert cfg.robot.twist_limits.apply(0.8, 0.0) == (0.5, 0.0, True)
    assert cfg.robot.twist_limits.apply(0.3, 0.1) == (0.3, 0.1, False)


def test_frames_compose_without_double_slashes():
    assert compose_frame('', 'odom') == 'odom'
    assert compose_frame('/', 'odom') == 'odom'
    assert compose_frame('/robot1/', '/odom') == 'robot1/odom'
    assert compose_frame('a//b', 'base_link/') == 'a/b/base_link'
    values = defaults()
    values['odom_frame_id'] = 'odom'
    assert build_config(values, namespace='/ns/r1').robot.odom_frame_id == 'ns/r1/odom'
    values['tf_frame_prefix_enable'] = False
    assert build_config(values, namespace='/ns/r1').robot.odom_frame_id == 'odom'


def test_covariance_diagonals_fill_6x6():
    cfg = config(pose_covariance_diagonal=[1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    cov = cfg.pose_covariance
    assert [cov[7 * i] for i in range(6)] == [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    assert sum(cov) == 21.0


@pytest.mark.parametrize('yaw', [0.0, 0.3, -2.0, math.pi, -math.pi + 1e-9, 3.0])
def test_quaternion_round_trip(yaw):
    x, y, z, w = yaw_to_quaternion(yaw)
    assert (x, y) == (0.0, 0.0)
    assert (z, w) == pytest.approx((math.sin(yaw / 2), math.cos(yaw / 2)), abs=1e-15)
    back = quaternion_to_yaw(x, y, z, w)
    assert math.cos(back - yaw) == pytest.approx(1.0, abs=1e-15)
    assert -math.pi < back <= math.pi
    # A scaled quaternion means the same rotation.
    assert quaternion_to_yaw(3 * x, 3 * y, 3 * z, 3 * w) == pytest.approx(back, abs=1e-12)
    with pytest.raises(ValueError):
        quaternion_to_yaw(0.0, 0.0, 0.0, 0.0)


def test_cmd_vel_type_auto_by_default_and_cmd_vel_stamped_still_holds_stamped():
    assert config().cmd_vel_type == 'auto'
    assert config(cmd_vel_stamped=True).cmd_vel_type == 'stamped'
    assert config(cmd_vel_stamped=True, cmd_vel_type='stamped').cmd_vel_type == 'stamped'
    assert config(cmd_vel_type='twist').cmd_vel_type == 'twist'
    with pytest.raises(ParamError, match="'cmd_vel_stamped' .* and 'cmd_vel_type' .* disagree"):
        config(cmd_vel_stamped=True, cmd_vel_type='twist')
    with pytest.raises(ParamError, match="'cmd_vel_type': 'Twist' is not allowed"):
        config(cmd_vel_type='Twist')


def test_encoder_parameters_map_onto_each_models_inputs():
    r, sigma, ticks = 0.3, 0.02, 1024  # [m], [rad/sqrt(rad)], [counts/rev]
    diff = config(odom_noise__wheel_angle_std=sigma, odom_noise__encoder_resolution=ticks,
                  odom_noise__left_wheel_scale_error=0.01).robot
    assert diff.encoder_motion_std == (sigma, sigma)
    assert diff.encoder_count == (2 * math.pi / ticks,) * 2
    assert diff.encoder_scale == (0.0, 0.01) and diff.encoder_std == (0.0, 0.0)
    # The speed of a car: a distance d is d / r of wheel rotation.
    car = config(model='bicycle', wheel_radius=r, odom_noise__wheel_angle_std=sigma,
                 odom_noise__encoder_resolution=ticks, odom_noise__steering_std=0.01).robot
    assert car.encoder_motion_std == (sigma * math.sqrt(r), 0.0)
    assert car.encoder_count == (2 * math.pi * r / ticks, 0.0)
    assert car.encoder_std == (0.0, 0.01)
    with pytest.raises(ParamError, match="'odom_noise.encoder_resolution': 100 is not allowed "
                                         "for model 'unicycle_dynamic'"):
        config(model='unicycle_dynamic', odom_noise__encoder_resolution=100)
    with pytest.raises(ParamError, match="'odom_noise.steering_std'.*applies to bicycle"):
        config(odom_noise__steering_std=0.1)


def test_the_deprecated_noise_keeps_its_meaning_with_a_conversion_line():
    from robodyn_ros.node.params import deprecation
    old = config(odom_noise__wheel_speed_std=0.05).robot
    assert old.encoder_std == (0.05, 0.05) and old.encoder_motion_std == (0.0, 0.0)
    line = deprecation('tb1.odom_noise.wheel_speed_std', 0.05)
    assert line.startswith("parameter 'tb1.odom_noise.wheel_speed_std' is deprecated")
    assert 'odom_noise.wheel_angle_std = wheel_speed_std / sqrt(typical |wheel speed| [rad/s])' \
        in line
    assert 'wheel_radius [m] * typical |v|' in deprecation('odom_noise.speed_std', 0.1)
    assert deprecation('odom_noise.wheel_speed_std', 0.0) is None
    assert deprecation('odom_noise.wheel_angle_std', 0.05) is None
