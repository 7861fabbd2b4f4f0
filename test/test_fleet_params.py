"""
A fleet's parameters, in-process: the per-robot forms of the one table and their validation.

The rows come from ``node.params.PARAMETERS`` (nothing here lists parameters by hand except the
node-level ones the issue names); the truth for frames, seeds and poses is written out here.
"""

import math
import pathlib
import zlib

import pytest
from rcl_interfaces.msg import ParameterType
from robodyn_ros.cli.common import parse_params_yaml
from robodyn_ros.node.config import build_config, fleet_configs
from robodyn_ros.node.fleet import fleet_summary, NAMED_IN_LOG
from robodyn_ros.node.params import (
    defaults, ParamError, PARAMETERS, ROBOT_PARAMETERS, robot_specs, SPECS, split_robot_param)

CONFIG = pathlib.Path(__file__).resolve().parent.parent / 'config'
# The parameters that are the node's, not a robot's (one tick, one clock, one fleet, one map).
NODE_LEVEL = {'publish_rate', 'tick_thread_priority', 'tick_spin', 'publish_clock',
              'real_time_factor', 'step_mode', 'step_count', 'robots', 'map', 'map_frame_id',
              'publish_map_odom_tf'}


def fleet(robots, **node_values):
    """Return the node's values with ``robots`` and the given overrides."""
    values = defaults()
    values['robots'] = list(robots)
    values.update(node_values)
    return values


def test_every_robot_level_row_has_a_per_robot_form_with_the_same_descriptor():
    assert {s.name for s in PARAMETERS} - {s.name for s in ROBOT_PARAMETERS} == NODE_LEVEL
    rows = robot_specs('r1')
    assert [r.name for r in rows] == [f'r1.{s.name}' for s in ROBOT_PARAMETERS]
    for row, spec in zip(rows, ROBOT_PARAMETERS):
        ours, theirs = row.descriptor(), spec.descriptor()
        assert ours.name == row.name and ours.type == theirs.type
        assert ours.read_only == theirs.read_only
        assert ours.floating_point_range == theirs.floating_point_range
        assert ours.integer_range == theirs.integer_range
        assert spec.description in ours.description
    assert SPECS['robots'].type_ == ParameterType.PARAMETER_STRING_ARRAY
    assert not SPECS['robots'].read_only and SPECS['robots'].default == []


def test_split_robot_param_knows_only_robot_level_forms_of_listed_robots():
    assert split_robot_param('r1.initial_pose.x', ['r1']) == ('r1', 'initial_pose.x')
    assert split_robot_param('r1.linear.x.max_velocity', ['r1']) == \
        ('r1', 'linear.x.max_velocity')
    assert split_robot_param('r1.publish_rate', ['r1']) is None  # node-level
    assert split_robot_param('r2.model', ['r1']) is None  # not a robot of the fleet
    assert split_robot_param('r1.nonsense', ['r1']) is None


def test_robots_default_to_the_node_values_with_namespaced_frames():
    configs = fleet_configs(fleet(['a', 'b'], wheel_radius=0.05), {'b.model': 'bicycle',
                                                                   'b.initial_pose.x': 2.0})
    assert list(configs) == ['a', 'b']
    a, b = configs['a'].robot, configs['b'].robot
    assert a.model == 'diff_drive' and a.params['wheel_radius'] == 0.05
    assert b.model == 'bicycle' and b.params == {'wheelbase': SPECS['wheelbase'].default}
    assert a.x0 == (0.0, 0.0, 0.0) and b.x0 == (2.0, 0.0, 0.0)
    assert (a.odom_frame_id, a.base_frame_id) == ('a/odom', 'a/base_link')
    assert (b.odom_frame_id, b.base_frame_id) == ('b/odom', 'b/base_link')


@pytest.mark.parametrize('namespace, prefix, own, expected', [
    ('/', '', None, ('r1/odom', 'r1/base_link')),
    ('/sim', '', None, ('sim/r1/odom', 'sim/r1/base_link')),
    ('/sim', 'fleet', None, ('fleet/r1/odom', 'fleet/r1/base_link')),
    ('/sim', 'fleet', 'mine', ('mine/odom', 'mine/base_link')),
])
def test_frames_compose_namespace_or_prefix_with_the_robot_name(
        namespace, prefix, own, expected):
    overrides = {} if own is None else {'r1.tf_frame_prefix': own}
    cfg = fleet_configs(fleet(['r1'], tf_frame_prefix=prefix), overrides, namespace)['r1']
    assert (cfg.robot.odom_frame_id, cfg.robot.base_frame_id) == expected


def test_each_robot_draws_its_own_noise_unless_it_sets_a_seed():
    configs = fleet_configs(fleet(['a', 'b', 'c'], noise_seed=7), {'c.noise_seed': 3})
    assert configs['a'].robot.noise_seed == 7 + zlib.crc32(b'a')
    assert configs['b'].robot.noise_seed == 7 + zlib.crc32(b'b')
    assert configs['c'].robot.noise_seed == 3


def test_an_empty_fleet_is_the_single_robot_unchanged():
    assert fleet_configs(defaults(), {}) == {}
    assert repr(build_config(defaults()).robot) == repr(build_config(fleet([])).robot)
    assert build_config(defaults()).robots == () and \
        build_config(fleet(['a', 'b'])).robots == ('a', 'b')  # the typed field the node reads


@pytest.mark.parametrize('names, reason', [
    (['1abc'], "'1abc' is not a valid robot name"),
    (['a b'], "'a b' is not a valid robot name"),
    (['a/b'], "'a/b' is not a valid robot name"),
    ([''], "'' is not a valid robot name"),
    (['~x'], "'~x' is not a valid robot name"),
    (['a', 'b', 'a'], "'a' is given twice"),
    (['initial_pose'], "it would read as the parameter 'initial_pose'"),
    (['model'], "it would read as the parameter 'model'"),
])
def test_invalid_robot_names_are_refused_with_the_reason(names, reason):
    with pytest.raises(ParamError, match=reason):
        fleet_configs(fleet(names), {})
    with pytest.raises(ParamError, match=reason):  # the node's own validation too
        build_config(fleet(names))


@pytest.mark.parametrize('overrides, reason', [
    ({'b.wheel_radius': -1.0}, r"parameter 'b\.wheel_radius': -1\.0 is out of range"),
    ({'b.model': 'tank'}, r"parameter 'b\.model': 'tank' is not allowed"),
    ({'b.odom_frame_id': 'a b'}, r"parameter 'b\.odom_frame_id': 'a b' is not allowed"),
    ({'b.linear.x.max_velocity': 0.5, 'b.linear.x.min_velocity': 0.1},
     r"parameter 'b\.linear\.x\.min_velocity': 0\.1 is above 0"),
    ({'b.process_noise_std': [0.1]}, r"robot 'b': parameter 'process_noise_std': 1 values"),
    ({'b.integrator': 'exact', 'b.model': 'unicycle_dynamic'}, None),
    ({'b.base_frame_id': 'odom'}, r"robot 'b': parameters 'odom_frame_id' and "
                                  r"'base_frame_id' are both 'b/odom'"),
])
def test_invalid_per_robot_values_are_refused_naming_the_robot(overrides, reason):
    if reason is None:  # accepted: unicycle_dynamic has an exact step now
        cfg = fleet_configs(fleet(['a', 'b']), overrides)['b']
        assert cfg.robot.method == 'exact'
        return
    with pytest.raises(ParamError, match=reason):
        fleet_configs(fleet(['a', 'b']), overrides)


def test_two_robots_cannot_share_a_body_frame():
    with pytest.raises(ParamError, match="robots 'a' and 'b' both have the body frame "
                                         "'base_link'"):
        fleet_configs(fleet(['a', 'b'], tf_frame_prefix_enable=False,
                            odom_frame_id='world'), {})
    # Without prefixes but with their own body frames, they may share an odom frame.
    configs = fleet_configs(fleet(['a', 'b'], tf_frame_prefix_enable=False,
                                  odom_frame_id='world'),
                            {'a.base_frame_id': 'a_base', 'b.base_frame_id': 'b_base'})
    assert [c.robot.odom_frame_id for c in configs.values()] == ['world', 'world']
    with pytest.raises(ParamError, match="odometry frame 'a_base' is the body frame of robot "
                                         "'a'"):
        fleet_configs(fleet(['a', 'b'], tf_frame_prefix_enable=False),
                      {'a.base_frame_id': 'a_base', 'b.odom_frame_id': 'a_base',
                       'b.base_frame_id': 'b_base'})


def test_the_shipped_fleet_config_is_a_mixed_fleet_on_a_grid():
    values = defaults()
    flat = parse_params_yaml((CONFIG / 'fleet.yaml').read_text(), 'fleet.yaml')
    robot_values = {k: v for k, v in flat.items() if k not in SPECS}
    values.update({k: v for k, v in flat.items() if k in SPECS})
    configs = fleet_configs(values, robot_values)
    models = {name: cfg.robot.model for name, cfg in configs.items()}
    assert sorted(set(models.values())) == ['bicycle', 'diff_drive']
    poses = sorted((cfg.robot.x0[0], cfg.robot.x0[1]) for cfg in configs.values())
    xs, ys = sorted({p[0] for p in poses}), sorted({p[1] for p in poses})
    assert poses == sorted((x, y) for x in xs for y in ys)  # a full grid
    assert len(xs) * len(ys) == len(configs) >= 4
    for name, cfg in configs.items():
        assert cfg.robot.base_frame_id == f'{name}/base_link'
    # Every per-robot key of the file is a per-robot form of a robot in the list.
    assert all(split_robot_param(k, configs) for k in robot_values)


def test_every_start_of_the_fleet_config_is_free_in_the_sample_map():
    # The sample room (config/sample_map.yaml, tools/make_sample_map.py): interior
    # [-4.8, 4.8] x [-3.8, 3.8], a box [2, 3] x [1, 1.5], a pillar of radius 0.4 at (-2, -1.5).
    values = defaults()
    flat = parse_params_yaml((CONFIG / 'fleet.yaml').read_text(), 'fleet.yaml')
    values.update({k: v for k, v in flat.items() if k in SPECS})
    configs = fleet_configs(values, {k: v for k, v in flat.items() if k not in SPECS})
    radii = set()
    for name, cfg in configs.items():
        x, y, _ = cfg.robot.x0
        r = cfg.robot.footprint_radius
        radii.add(r)
        assert r > 0.0, name
        assert -4.8 + r <= x <= 4.8 - r and -3.8 + r <= y <= 3.8 - r, name
        box = math.hypot(max(2.0 - x, 0.0, x - 3.0), max(1.0 - y, 0.0, y - 1.5))
        assert box >= r, name
        assert math.hypot(x + 2.0, y + 1.5) >= 0.4 + r, name
        for other, o in configs.items():  # and clear of each other
            if other != name:
                gap = math.hypot(x - o.robot.x0[0], y - o.robot.x0[1])
                assert gap >= r + o.robot.footprint_radius, (name, other)
    assert radii == {0.105, 0.2}


def test_a_fleet_has_one_map_and_a_world_per_robot():
    # map, map_frame_id and publish_map_odom_tf are the node's; the scan, its frame and the
    # world's seeds are per robot (frames composed like odom and base_link).
    configs = fleet_configs(fleet(['a', 'b'], map='config/sample_map.yaml',
                                  publish_map_odom_tf=True, **{'scan.noise_seed': 5}),
                            {'b.scan_frame_id': 'laser', 'b.scan.x': 0.1,
                             'a.publish_scan_tf': False})
    for name, cfg in configs.items():
        assert cfg.world.map_path == 'config/sample_map.yaml'
        assert cfg.world.map_frame_id == 'map' and cfg.world.publish_map_odom_tf
        assert cfg.world.scan_noise_seed == (5 + zlib.crc32(name.encode())) % 2**62
    assert configs['a'].world.scan_frame_id == 'a/base_scan'
    assert configs['b'].world.scan_frame_id == 'b/laser'
    assert configs['b'].world.laser.mount == (0.1, 0.0, 0.0)
    assert configs['a'].world.laser.mount == (0.0, 0.0, 0.0)
    assert not configs['a'].world.publish_scan_tf and configs['b'].world.publish_scan_tf
    assert split_robot_param('b.map', configs) is None  # the node's one map: no b.map
    assert split_robot_param('b.scan.range_max', configs) == ('b', 'scan.range_max')


def test_robot_footprints_are_allowed_in_a_fleet():
    # The fleet engine keeps robots with a footprint from driving into each other.
    configs = fleet_configs(fleet(['a', 'b']), {'b.footprint_radius': 0.2})
    assert configs['b'].robot.footprint_radius == 0.2


def test_the_start_up_line_names_a_small_fleet_and_counts_a_large_one():
    small = [('tb0', 'diff_drive', 'exact'), ('car0', 'bicycle', 'rk4')]
    assert fleet_summary(small) == 'tb0 diff_drive (exact), car0 bicycle (rk4)'
    large = [(f'r{k}', 'unicycle', 'exact') for k in range(1000)]
    large[500] = ('car', 'bicycle', 'rk4')
    line = fleet_summary(large)
    assert line == '999 unicycle (exact), 1 bicycle (rk4); r0 ... r999'
    edge = [(f'r{k}', 'unicycle', 'exact') for k in range(NAMED_IN_LOG)]
    assert fleet_summary(edge).count('unicycle') == NAMED_IN_LOG
