"""
replay with the node's map reproduces the recorded scans (real DDS recording made here).

sim_node scans the analytic room of test/scenes.py with Gaussian range noise; the recorder
starts only after the node has made scans, so the replay must find how many noise draws came
before the recording. The truth: the recorded scans themselves, which the replay recomputes
from its own true pose through core.world.scan, to within one float32 step of each range
(the start pose comes back through the recorded quaternion).
"""

import subprocess

from geometry_msgs.msg import Twist
import numpy as np
import pytest
from robodyn_ros.bag import BagReader
from robodyn_ros.bag.recording import load_recording
from robodyn_ros.bag.scans import load_scans, ulp_distance
from rosproc import deliver, exe_path, RosProcess, sim_session
import scenes
from sensor_msgs.msg import LaserScan

pytestmark = pytest.mark.dds
PIL = pytest.importorskip('PIL.Image', reason='Pillow (python3-pil) is not installed')


def test_ulp_distance():
    one = np.float32(1.0)
    assert ulp_distance(one, np.nextafter(one, np.float32(2.0))) == 1
    assert ulp_distance(np.float32(-0.0), np.float32(0.0)) == 0
    assert ulp_distance(np.float32(np.inf), np.float32(np.inf)) == 0
    assert ulp_distance(np.float32(-1e-45), np.float32(1e-45)) == 2  # across zero
    assert ulp_distance(one, np.float32(np.inf)) > 1000


def test_replay_recomputes_the_recorded_noisy_scans(tmp_path):
    room = scenes.write_room_map(tmp_path)
    params = tmp_path / 'params.yaml'
    params.write_text('robodyn_sim:\n  ros__parameters:\n    model: unicycle\n'
                      f'    map: {room}\n    cmd_vel_timeout: 0.0\n'
                      '    scan.rate: 25.0\n    scan.x: 0.1\n    scan.noise_std: 0.02\n'
                      '    scan.noise_seed: 3\n')
    bag, out = tmp_path / 'bag', tmp_path / 'replayed'
    with sim_session(params_files=[str(params)]) as (_node, probe):
        pub = probe.publisher('cmd_vel', Twist)
        probe.wait_for_subscriber('cmd_vel', Twist)
        msg = Twist()
        msg.linear.x, msg.angular.z = 0.3, 0.5
        pub.publish(msg)
        deliver(pub)
        probe.wait_for('scan', LaserScan, count=5, timeout=20.0)  # scans before the recording
        topics = ['cmd_input_applied', 'odom', 'ground_truth', 'scan']
        with RosProcess(probe.context.get_domain_id(), exe_path('record'),
                        args=['-o', str(bag), *topics]) as rec:
            rec.wait_for_output('recording')
            mine = {'odom': 1, 'scan': 1}  # the probe's own subscriptions
            probe.wait_until(lambda: all(probe.node.count_subscribers(t) > mine.get(t, 0)
                                         for t in topics), 10.0, 'the recorder on its topics')
            probe.clear()
            probe.wait_for('scan', LaserScan, count=40, timeout=30.0)
            assert rec.stop() == 0, rec.output()
    run = subprocess.run([exe_path('replay'), str(bag), '--params-file', str(params), '-o',
                          str(out)], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stdout + run.stderr
    line = next(x for x in run.stdout.splitlines() if x.startswith('scans: '))
    assert line.endswith('-> PASS') and ', 0 range(s) beyond 1' in line
    skipped = int(line.split(' earlier scan(s)')[0].rsplit('(', 1)[1].split(', ')[-1])
    assert skipped >= 5  # the node had scanned before the recorder started
    with BagReader(bag) as reader:
        recorded = load_scans(reader)
        rec = load_recording(reader)
    with BagReader(out) as reader:
        replayed = load_scans(reader)
    # The replay starts at the last odom tick before the first recorded applied input (the
    # recorder may match cmd_input_applied a few ticks after odom): every scan from there on.
    before = rec.odom_ns[rec.odom_ns < rec.command_ns[0]]
    start_ns = before[-1] if len(before) else rec.odom_ns[0]
    expected = recorded.stamps[recorded.stamps >= start_ns]
    assert len(expected) >= 30 and set(replayed.stamps) <= set(expected)
    assert len(replayed.stamps) >= len(expected) - 1  # all but one at the start tick
    same = np.isin(recorded.stamps, replayed.stamps)
    assert np.max(ulp_distance(replayed.ranges, recorded.ranges[same])) <= 1
    assert replayed.frame_id == recorded.frame_id
    wrong = subprocess.run([exe_path('replay'), str(bag), '--params-file', str(params), '-p',
                            'scan.noise_seed:=4'], capture_output=True, text=True, timeout=120)
    assert wrong.returncode == 2 and wrong.stderr.count('\n') == 1
    assert 'scan.noise_seed 4' in wrong.stderr
