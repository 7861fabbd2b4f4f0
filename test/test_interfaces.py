"""
The interface packages robodyn_ros keeps in interfaces/ (tf2_msgs, ackermann_msgs).

On the PyPI route ``./robodyn setup`` builds them (tools/build_interfaces.py); on a ROS install
they come from the distribution. Either way they must be the Jazzy types: the type hashes a
publisher announces on DDS are compared with the ones of a Jazzy install, written here.
Without the packages (a machine without CMake or a compiler) the hash tests skip naming them.
"""

import importlib
import os
import pathlib
import subprocess
import sys

import pytest
from rclpy.node import Node
from rosproc import rclpy_context

REPO = pathlib.Path(__file__).resolve().parent.parent
BUILD = REPO / 'tools' / 'build_interfaces.py'

#: The type hashes of a ROS 2 Jazzy install (``ros2 topic info -v`` on its own publishers).
JAZZY_TYPE_HASHES = {
    ('tf2_msgs', 'TFMessage'):
        'RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087',
    ('ackermann_msgs', 'AckermannDriveStamped'):
        'RIHS01_48ca7612a08d3bb72744fd98b71b7cf2ea24c6ad50fa4e1aa0bbad963c90d8cf',
}


def _message_type(package: str, name: str):
    """Import ``package.msg.name`` or skip the test naming the package."""
    try:
        return getattr(importlib.import_module(f'{package}.msg'), name)
    except ImportError as exc:
        pytest.skip(f'{package} is not importable ({exc}); ./robodyn setup builds it where '
                    'cmake, a C/C++ compiler and the Python headers are installed')


@pytest.mark.parametrize(('package', 'name'), sorted(JAZZY_TYPE_HASHES))
def test_announced_type_hash_is_the_jazzy_one(package, name):
    msg_type = _message_type(package, name)
    with rclpy_context() as context:
        node = Node('type_hash_probe', context=context)
        topic = f'/type_hash_{package}'
        node.create_publisher(msg_type, topic, 10)
        infos = node.get_publishers_info_by_topic(topic)
        assert [info.topic_type for info in infos] == [f'{package}/msg/{name}']
        assert str(infos[0].topic_type_hash) == JAZZY_TYPE_HASHES[package, name]
        node.destroy_node()


def test_interface_packages_are_ignored_by_colcon():
    """They must never shadow a ROS install's own packages in a workspace build."""
    assert (REPO / 'interfaces' / 'COLCON_IGNORE').is_file()
    colcon = pathlib.Path(sys.executable).parent / 'colcon'
    listed = subprocess.run([str(colcon), 'list', '--names-only', '--base-paths',
                             str(REPO / 'interfaces')], capture_output=True, text=True,
                            timeout=60, check=True)
    assert listed.stdout.split() == []
    packages = sorted(p.parent.name for p in (REPO / 'interfaces').glob('*/package.xml'))
    assert packages == ['ackermann_msgs', 'tf2_msgs']


def _run_build(*args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(BUILD), *args], capture_output=True, text=True,
                          timeout=120, env=env)


def test_nothing_is_built_where_the_packages_import():
    for package, name in JAZZY_TYPE_HASHES:
        _message_type(package, name)
    result = _run_build('--prefix', sys.prefix)
    assert (result.returncode, result.stdout, result.stderr) == (0, '', '')


def test_missing_tools_give_one_line_and_build_nothing(tmp_path):
    """A package that does not import, no cmake on PATH: one line naming what is missing."""
    source = tmp_path / 'src'
    (source / 'robodyn_absent_msgs').mkdir(parents=True)
    (source / 'robodyn_absent_msgs' / 'package.xml').write_text('<package/>\n')
    prefix = tmp_path / 'prefix'
    prefix.mkdir()
    bare = tmp_path / 'bin'  # a PATH with the interpreter only: no cmake, make or compiler
    bare.mkdir()
    (bare / 'python3').symlink_to(sys.executable)
    env = dict(os.environ, PATH=str(bare))
    result = _run_build('--prefix', str(prefix), '--source', str(source), env=env)
    assert result.returncode == 3, result.stderr
    assert result.stdout == ''
    lines = result.stderr.splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith('robodyn: cannot build robodyn_absent_msgs (missing: cmake, ')
    assert 'a C++ compiler' in lines[0]
    assert '/tf and Ackermann input are off' in lines[0]
    assert list(prefix.iterdir()) == []


@pytest.mark.parametrize(('package', 'name'), sorted(JAZZY_TYPE_HASHES))
def test_bag_typestore_hash_is_the_jazzy_one(package, name):
    """The bag layer writes these types with Jazzy's hash (ackermann_msgs: from its share)."""
    _message_type(package, name)
    from robodyn_ros.bag.typestore import knows_type, type_hash
    msgtype = f'{package}/msg/{name}'
    assert knows_type(msgtype)
    assert type_hash(msgtype) == JAZZY_TYPE_HASHES[package, name]
