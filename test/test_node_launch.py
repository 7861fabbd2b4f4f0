"""
launch/sim.launch.py and the shipped config files.

The launch file is run for real where ``launch`` and ``launch_ros`` are importable (a full
Jazzy install); here, without them, that test is skipped and says so. Its syntax tree is
checked everywhere against what Jazzy's launch 3.4.0 takes: a substitution's list holds text
and substitutions, never a nested list, and the default parameters file it performs to is
the shipped config named by ``config``. The config files are
checked everywhere: each is a valid ``robodyn_sim`` parameter set for the table, and the
unicycle one is the textbook robot.
"""

import ast
import importlib
import importlib.util
import math
import os
import pathlib

import pytest
from robodyn_ros.node.config import build_config
from robodyn_ros.node.params import defaults, SPECS
import yaml

REPO = pathlib.Path(__file__).resolve().parent.parent
LAUNCH = REPO / 'launch' / 'sim.launch.py'
CONFIGS = ('diff_drive', 'unicycle', 'bicycle')


def _has(module, attr):
    """Return whether ``module`` is importable and has ``attr`` (a real package)."""
    if importlib.util.find_spec(module) is None:
        return False
    try:
        return hasattr(importlib.import_module(module), attr) or \
            importlib.util.find_spec(f'{module}.{attr}') is not None
    except ImportError:
        return False


def load_config(name):
    """Return the ros__parameters of config/<name>.yaml."""
    data = yaml.safe_load((REPO / 'config' / f'{name}.yaml').read_text())
    assert list(data) == ['robodyn_sim']
    return data['robodyn_sim']['ros__parameters']


@pytest.mark.parametrize('name', CONFIGS)
def test_config_is_a_valid_parameter_set(name):
    params = load_config(name)
    unknown = set(params) - set(SPECS)
    assert not unknown
    values = defaults()
    values.update(params)
    cfg = build_config(values)
    assert cfg.robot.model == name


def test_unicycle_config_is_the_textbook_robot():
    cfg = build_config({**defaults(), **load_config('unicycle')})
    assert cfg.robot.limits.upper == (0.75, 1.0) and cfg.robot.limits.lower == (-0.75, -1.0)


def test_launch_file_declares_its_arguments():
    tree = ast.parse(LAUNCH.read_text())
    funcs = [n.name for n in tree.body if isinstance(n, ast.FunctionDef)]
    assert 'generate_launch_description' in funcs
    declared = {node.args[0].value for node in ast.walk(tree)
                if isinstance(node, ast.Call) and getattr(node.func, 'id', '') ==
                'DeclareLaunchArgument'}
    assert {'config', 'params_file', 'namespace', 'use_sim_time'} <= declared
    defaults_ = {kw.value.value for node in ast.walk(tree) if isinstance(node, ast.Call)
                 for kw in node.keywords if kw.arg == 'default_value' and
                 isinstance(kw.value, ast.Constant)}
    assert 'diff_drive' in defaults_ and (REPO / 'config' / 'diff_drive.yaml').exists()


def _launch_names(tree):
    """Return the names generate_launch_description assigns, each to its expression."""
    func = next(n for n in tree.body if isinstance(n, ast.FunctionDef))
    return {t.id: n.value for n in ast.walk(func) if isinstance(n, ast.Assign)
            for t in n.targets}


def _item(node, names, context):
    """Perform one item of a substitution list: text or a substitution (launch 3.4.0)."""
    node = names.get(getattr(node, 'id', None), node)
    assert not isinstance(node, (ast.List, ast.Tuple)), \
        f'a list nested in a substitution list: {ast.unparse(node)}'
    return _perform(node, names, context)


def _perform(node, names, context):
    """Perform a launch-file expression: a list concatenates, the substitutions as launch."""
    node = names.get(getattr(node, 'id', None), node)
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return node.value
    if isinstance(node, ast.List):
        return ''.join(_item(e, names, context) for e in node.elts)
    func, args = node.func.id, node.args
    if func == 'LaunchConfiguration':
        return context[args[0].value]
    if func == 'FindPackageShare':
        return f'/share/{args[0].value}'
    assert func == 'PathJoinSubstitution', ast.unparse(node)
    return os.path.join(*(_item(e, names, context) for e in args[0].elts))


def test_launch_substitutions_take_what_launch_3_4_0_takes():
    tree = ast.parse(LAUNCH.read_text())
    names = _launch_names(tree)
    calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call) and
             getattr(n.func, 'id', '').endswith(('Substitution', 'Configuration', 'Share'))]
    assert {'PathJoinSubstitution', 'LaunchConfiguration', 'FindPackageShare'} <= \
        {c.func.id for c in calls}
    for call in calls:
        for arg in call.args:
            arg = names.get(getattr(arg, 'id', None), arg)
            for element in getattr(arg, 'elts', ()):
                element = names.get(getattr(element, 'id', None), element)
                assert not isinstance(element, (ast.List, ast.Tuple)), ast.unparse(call)
    default = next(kw.value for n in ast.walk(tree) if isinstance(n, ast.Call) and
                   getattr(n.func, 'id', '') == 'DeclareLaunchArgument' and
                   n.args[0].value == 'params_file' for kw in n.keywords
                   if kw.arg == 'default_value')
    path = _perform(default, names, {'config': 'unicycle'})
    assert path == '/share/robodyn_ros/config/unicycle.yaml'
    assert (REPO / 'config' / 'unicycle.yaml').exists()


def test_a_nested_substitution_list_is_refused_by_the_check():
    nested = ast.parse("PathJoinSubstitution([FindPackageShare('robodyn_ros'), 'config', "
                       "[LaunchConfiguration('config'), '.yaml']])", mode='eval').body
    with pytest.raises(AssertionError, match='nested'):
        _perform(nested, {}, {'config': 'unicycle'})


@pytest.mark.dds
def test_launch_starts_the_node():
    # (the repository's own launch/ folder would import as an empty namespace package)
    missing = [m for m, attr in (('launch', 'LaunchService'), ('launch_ros', 'actions'))
               if not _has(m, attr)]
    if missing:
        pytest.skip(f'{" and ".join(missing)} not importable in this environment (no full '
                    'ROS 2 install); the launch file is not run here')
    import asyncio
    import os

    from launch import LaunchDescription, LaunchService
    from launch.actions import IncludeLaunchDescription
    from launch.launch_description_sources import PythonLaunchDescriptionSource
    from nav_msgs.msg import Odometry
    from rosproc import allocate_domain, Probe, ros_env

    with allocate_domain() as lease:
        os.environ.update(ros_env(lease.domain_id))
        service = LaunchService()
        service.include_launch_description(LaunchDescription([IncludeLaunchDescription(
            PythonLaunchDescriptionSource(str(LAUNCH)),
            launch_arguments={'config': 'unicycle'}.items())]))
        loop = asyncio.new_event_loop()
        task = loop.create_task(service.run_async())
        try:
            with Probe(lease.domain_id) as probe:
                deadline = loop.time() + 20.0
                msgs = probe.subscribe('odom', Odometry)
                while not msgs and loop.time() < deadline:
                    loop.run_until_complete(asyncio.sleep(0.05))
                    probe.spin_for(0.05)
                assert msgs, 'no odom from the launched node'
                assert msgs[0].header.frame_id == 'odom'
                assert not math.isnan(msgs[0].pose.pose.position.x)
        finally:
            service.shutdown()
            loop.run_until_complete(task)
            loop.close()
