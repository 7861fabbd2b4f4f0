"""
Scenario runs on real DDS: the ``sim`` fixture, the example scenarios, lockstep reproducibility.

Independent truths: the unicycle's exact arc under a held command (x = v/w sin(w t), y = v/w
(1 - cos(w t))) at t = n dt; a teleport puts the robot at the given pose at rest; the sample
map's east wall has its inner face at x = 4.8 m (config/sample_map.yaml), so a robot of
footprint 0.2 m stopped by it stands within one step of x = 4.6 m; two lockstep runs of the
same scenario record the same messages at the same stamps (the second judged against the
first as its golden bag with zero tolerance).
"""

import dataclasses
import math
import pathlib
import re
import subprocess
from xml.etree import ElementTree

from geometry_msgs.msg import Twist
import pytest
from rclpy.serialization import deserialize_message
from robodyn_ros.bag.reader import BagReader
from robodyn_ros.testing import scenario
from robodyn_ros.testing.sim import message_class
from rosproc import allocate_domain, exe_path, ros_env

pytestmark = pytest.mark.dds

EXAMPLES = pathlib.Path(__file__).resolve().parent.parent / 'examples' / 'scenarios'
RATE = 10.0  # [Hz] (the example scenarios')


@pytest.mark.sim('unicycle', params={'publish_rate': RATE, 'cmd_vel_timeout': 0.0})
def test_sim_fixture_steps_teleports_and_resets(sim):
    v, w, n = 0.5, 0.4, 30  # [m/s], [rad/s], ticks
    cmd = Twist()
    cmd.linear.x, cmd.angular.z = v, w
    sim.publish('cmd_vel', cmd)
    sim.step(n)
    t = n / RATE
    assert sim.now == pytest.approx(t, abs=1e-12)
    x, y, yaw = sim.pose()
    assert (x, y, yaw) == pytest.approx((v / w * math.sin(w * t), v / w * (1 - math.cos(w * t)),
                                         w * t), abs=1e-9)
    odom = sim.odometry()
    assert odom.pose.pose.position.x == pytest.approx(x, abs=1e-12)
    assert odom.twist.twist.linear.x == pytest.approx(v, abs=1e-12)

    sim.teleport('', 1.0, -2.0, 0.5)
    sim.step(3)
    assert sim.pose() == pytest.approx((1.0, -2.0, 0.5), abs=1e-9)  # at rest: command dropped
    sim.reset()
    assert sim.run_until(lambda s: s.pose() == pytest.approx((0.0, 0.0, 0.0), abs=1e-12), 1.0)
    assert not sim.collisions and not sim.misses
    assert sim.mode.startswith('lockstep')


def messages(path):
    """(topic, stamp, message) of a bag; messages compared decoded (CDR padding is not)."""
    with BagReader(path) as reader:
        types = {name: info.msgtype for name, info in reader.topics.items()}
        return [(topic, t, deserialize_message(data, message_class(types[topic])))
                for topic, t, data in reader.messages(sorted(types))]


def test_two_lockstep_runs_record_identical_bags(tmp_path):
    short = dataclasses.replace(scenario.load(EXAMPLES / 'three_goals.yaml'), duration=4.0)
    first = scenario.run(short, bag=tmp_path / 'a')
    exact = {'bag': str(tmp_path / 'a'), 'tolerance_position': 0.0, 'tolerance_heading': 0.0}
    second = scenario.run(dataclasses.replace(short, golden=exact), bag=tmp_path / 'b')
    a, b = messages(tmp_path / 'a'), messages(tmp_path / 'b')
    topics = {topic for topic, _, _ in a}
    assert topics == {'/odom', '/ground_truth', '/cmd_vel', '/goal_pose'}
    assert len([m for m in a if m[0] == '/ground_truth']) == round(4.0 * RATE)
    assert a == b
    assert not first.misses and not second.misses
    golden = [c for c in second.checks if c.criterion == 'golden']
    assert [(c.measured, c.passed) for c in golden] == [('0 m, 0 rad', True)]


def test_example_scenarios_pass_and_the_overshooting_gain_fails(tmp_path):
    junit = tmp_path / 'results.xml'
    files = [str(EXAMPLES / 'three_goals.yaml'), str(EXAMPLES / 'wall_overshoot.yaml')]
    with allocate_domain() as lease:
        done = subprocess.run([exe_path('scenario'), *files, '--junit', str(junit),
                               '--domain-id', str(lease.domain_id)], capture_output=True,
                              text=True, timeout=600, env=ros_env(lease.domain_id))
    out = done.stdout + done.stderr
    assert done.returncode == 1, out
    suites = ElementTree.parse(junit).getroot().findall('testsuite')
    assert [s.get('failures') for s in suites][0] == '0', out
    failed = {c.get('name'): c.find('failure') for c in suites[1].iter('testcase')}
    assert failed['no_collision'] is not None and failed['reach_by'] is not None, out
    where = re.search(r"robot '' hit the map at \((-?[\d.]+), (-?[\d.]+)\) m",
                      failed['no_collision'].text)
    assert where, failed['no_collision'].text
    assert 4.6 - 0.75 / RATE - 0.01 <= float(where[1]) <= 4.6 + 0.005
    assert abs(float(where[2])) < 0.2
    assert re.search(r'result: PASS', out) and re.search(r'result: FAIL', out)
