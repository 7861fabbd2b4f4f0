"""
The executable the DDS tests start is the installed one, found as ``ros2 run`` finds it.

rosproc resolves ``<prefix>/lib/robodyn_ros/sim_node`` through the ament index
(``AMENT_PREFIX_PATH``): the project's environment under ``./robodyn test``,
``install/robodyn_ros`` under ``colcon test`` in a workspace. This test checks that the process
really runs that file and that it serves DDS; test_package_layout runs it under ``colcon test`` and
reads the path it records (``started_executable`` in the JUnit report) to prove the colcon route.
"""

import os
import pathlib

from nav_msgs.msg import Odometry
import pytest
from rosproc import exe_path, package_prefix, sim_session

pytestmark = pytest.mark.dds


def _cmdline(pid: int) -> list[str]:
    """Return a process's argument vector as the kernel holds it."""
    return pathlib.Path(f'/proc/{pid}/cmdline').read_bytes().decode().split('\0')[:-1]


def test_sim_node_runs_from_the_ament_prefix(record_property):
    prefix = package_prefix()
    expected = prefix / 'lib' / 'robodyn_ros' / 'sim_node'
    assert expected.is_file() and os.access(expected, os.X_OK), expected
    assert str(prefix) in os.environ['AMENT_PREFIX_PATH'].split(os.pathsep)
    with sim_session({'model': 'unicycle'}) as (proc, probe):
        assert proc.cmd[0] == exe_path('sim_node') == str(expected)
        # A script with a shebang runs as `<interpreter> <script> ...`: the script is ours.
        assert str(expected) in _cmdline(proc.proc.pid)[:2], _cmdline(proc.proc.pid)
        record_property('started_executable', str(expected))
        odom = probe.wait_for('odom', Odometry, count=3)
        assert odom[0].header.frame_id == 'odom'
        assert proc.stop() == 0, proc.output()
