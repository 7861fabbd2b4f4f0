"""
The drive executable: profile shapes (closed forms), command files, and what it publishes.

Profiles are checked as functions of time against their definitions; one DDS run per message
kind checks the installed executable publishes them (Twist, TwistStamped, wheel speeds).
"""

import math
import subprocess
import time

from geometry_msgs.msg import Twist, TwistStamped
import pytest
from robodyn_ros.node.drive import DriveError, file_profile, load_command_file, make_profile
import rosproc
from std_msgs.msg import Float64MultiArray

SHAPE = {'linear': 0.2, 'angular': 0.5, 'radius': 0.4, 'side': 1.0, 'step_time': 1.0,
         'ramp_time': 2.0, 'period': 4.0}


def test_profile_shapes():
    circle = make_profile('circle', **SHAPE)
    assert circle(3.0) == (0.2, 0.5)  # w = v / R
    eight = make_profile('figure-eight', **SHAPE)
    loop = 2 * math.pi * 0.4 / 0.2  # one circle [s]
    assert eight(0.5 * loop) == (0.2, 0.5) and eight(1.5 * loop) == (0.2, -0.5)
    assert eight(2.5 * loop) == (0.2, 0.5)
    square = make_profile('square', **SHAPE)
    straight, turn = 1.0 / 0.2, 0.5 * math.pi / 0.5
    assert square(0.5 * straight) == (0.2, 0.0)
    assert square(straight + 0.5 * turn) == (0.0, 0.5)
    assert square(straight + turn + 0.1) == (0.2, 0.0)
    step = make_profile('step', **SHAPE)
    assert step(0.99) == (0.0, 0.0) and step(1.0) == (0.2, 0.5)
    ramp = make_profile('ramp', **SHAPE)
    assert ramp(1.0) == pytest.approx((0.1, 0.25)) and ramp(5.0) == (0.2, 0.5)
    slalom = make_profile('slalom', **SHAPE)
    assert slalom(1.0) == pytest.approx((0.2, 0.5)) and slalom(3.0) == pytest.approx((0.2, -0.5))
    with pytest.raises(DriveError):
        make_profile('circle', **{**SHAPE, 'radius': 0.0})


def test_command_file(tmp_path):
    path = tmp_path / 'cmds.txt'
    path.write_text('# t v w\n0.0 0.1 0.0\n1.5, 0.2, -0.3  # comma separated\n\n3 0 0\n')
    rows = load_command_file(str(path))
    assert rows == [(0.0, 0.1, 0.0), (1.5, 0.2, -0.3), (3.0, 0.0, 0.0)]
    held = file_profile(rows)
    assert held(1.49) == (0.1, 0.0) and held(1.5) == (0.2, -0.3) and held(9.0) == (0.0, 0.0)
    for bad in ('0 1\n', '0 1 x\n', '1 0 0\n0 0 0\n', '0 nan 0\n', '# nothing\n'):
        path.write_text(bad)
        with pytest.raises(DriveError):
            load_command_file(str(path))


def _drive(domain: int, *args: str) -> rosproc.RosProcess:
    return rosproc.RosProcess(domain, rosproc.exe_path('drive'),
                              args=[*args, '--start-delay', '0.2'])


@pytest.mark.dds
@pytest.mark.parametrize('args', [('--wheel-radius', '0'), ('--wheel-radius', '-0.03'),
                                  ('--wheel-separation', 'nan'), ('--rate', '0')])
def test_drive_refuses_bad_options_in_one_line(args):
    run = subprocess.run([rosproc.exe_path('drive'), '--type', 'wheels', *args],
                         capture_output=True, text=True, timeout=60, stdin=subprocess.DEVNULL)
    assert run.returncode == 2, run.stderr
    assert run.stderr.startswith('drive: error:') and run.stderr.count('\n') == 1, run.stderr


def test_drive_publishes_each_kind(tmp_path):
    r, sep = 0.05, 0.3
    with rosproc.allocate_domain() as lease, rosproc.Probe(lease.domain_id) as probe:
        twists = probe.subscribe('/cmd_vel', Twist)
        with _drive(lease.domain_id, '--profile', 'circle', '--linear', '0.3', '--radius',
                    '0.6', '--rate', '50', '--duration', '1.0') as proc:
            probe.wait_until(lambda: proc.returncode is not None, 30.0, 'drive to finish')
            assert proc.returncode == 0, proc.output()
        # drive ends with a zero command, acknowledged before it exits: once that is taken,
        # every earlier one is too.
        probe.wait_until(lambda: twists and (twists[-1].linear.x, twists[-1].angular.z) ==
                         (0.0, 0.0), 30.0, 'the final stop on /cmd_vel')
        assert len(twists) >= 40
        assert all((m.linear.x, m.angular.z) == (0.3, 0.5) for m in twists[:-1])
        assert (twists[-1].linear.x, twists[-1].angular.z) == (0.0, 0.0)  # the final stop

        wheels = probe.subscribe('/wheel_speeds', Float64MultiArray)
        with _drive(lease.domain_id, '--type', 'wheels', '--profile', 'constant', '--linear',
                    '0.2', '--angular', '1.0', '--wheel-radius', str(r), '--wheel-separation',
                    str(sep), '--duration', '0.5') as proc:
            probe.wait_until(lambda: proc.returncode is not None, 30.0, 'drive to finish')
        probe.wait_until(lambda: wheels and list(wheels[-1].data) == [0.0, 0.0], 30.0,
                         'the final stop on /wheel_speeds')
        left, right = (0.2 - 1.0 * sep / 2) / r, (0.2 + 1.0 * sep / 2) / r
        assert wheels and all(list(m.data) == pytest.approx([left, right])
                              for m in wheels[:-1])

        stamped = probe.subscribe('/cmd_vel_stamped', TwistStamped)
        path = tmp_path / 'cmds.txt'
        path.write_text('0 0.1 0\n0.3 0.2 0.4\n')
        before = time.time()
        with _drive(lease.domain_id, '--type', 'stamped', '--topic', 'cmd_vel_stamped',
                    '--file', str(path), '--duration', '0.8') as proc:
            probe.wait_until(lambda: proc.returncode is not None, 30.0, 'drive to finish')
        probe.wait_until(lambda: stamped and (stamped[-1].twist.linear.x,
                                              stamped[-1].twist.angular.z) == (0.0, 0.0), 30.0,
                         'the final stop on /cmd_vel_stamped')
        values = [(m.twist.linear.x, m.twist.angular.z) for m in stamped]
        assert values[0] == (0.1, 0.0) and (0.2, 0.4) in values and values[-1] == (0.0, 0.0)
        assert values.index((0.2, 0.4)) >= 10  # 0.3 s at 50 Hz
        stamps = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in stamped]
        assert all(before < s < time.time() for s in stamps)
