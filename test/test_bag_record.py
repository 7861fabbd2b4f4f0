"""
The record executable over real DDS: nothing received is lost, and it stops cleanly.

A probe publishes known messages; the installed ``record`` runs as a separate process on its
own domain. Every message acknowledged by the recorder before SIGINT / SIGTERM must be in the
bag, decoded field by field, with the publisher's type hash and receive timestamps.
"""

import signal
import subprocess
import time

from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import Odometry
import pytest
from rclpy.duration import Duration
from robodyn_ros.bag import BagReader, BagWriter
from robodyn_ros.cli.record import Recorder
import rosproc

N = 300


def _odom(i: int) -> Odometry:
    msg = Odometry()
    msg.header.stamp.sec = 1000 + i
    msg.header.frame_id = 'odom'
    msg.child_frame_id = 'base_link'
    msg.pose.pose.position.x = 0.001 * i
    msg.pose.pose.orientation.w = 1.0
    msg.twist.twist.angular.z = -0.002 * i
    return msg


def _record(domain: int, bag, *args: str) -> rosproc.RosProcess:
    proc = rosproc.RosProcess(domain, rosproc.exe_path('record'), args=['-o', str(bag), *args])
    proc.wait_for_output('recording')
    return proc


@pytest.mark.dds
@pytest.mark.parametrize('storage, sig', [('mcap', signal.SIGINT),
                                          ('sqlite3', signal.SIGTERM),
                                          ('mcap', signal.SIGHUP)])
def test_record_round_trip(tmp_path, storage, sig):
    bag = tmp_path / 'bag'
    with rosproc.allocate_domain() as lease, rosproc.Probe(lease.domain_id) as probe:
        with _record(lease.domain_id, bag, '--storage', storage, '/odom', 'cmd_vel', 'pose',
                     '--type', 'odom:=nav_msgs/msg/Odometry',
                     '--type', 'cmd_vel:=geometry_msgs/Twist') as rec:
            # odom and cmd_vel are subscribed at once; pose is learned from the graph.
            for topic, cls in (('/odom', Odometry), ('/cmd_vel', Twist),
                               ('/pose', PoseStamped)):
                # Deep publisher queues: a burst must not overwrite unsent samples.
                probe.publisher(topic, cls, rosproc.COLLECT)
                probe.wait_for_subscriber(topic, cls)
            before = time.time_ns()
            odom_pub = probe.publisher('/odom', Odometry, rosproc.COLLECT)
            for i in range(N):
                odom_pub.publish(_odom(i))
                if i % 10 == 0:
                    twist = Twist()
                    twist.linear.x = 0.01 * i
                    probe.publish('/cmd_vel', twist)
            pose = PoseStamped()
            pose.pose.position.y = 4.5
            probe.publish('/pose', pose)
            for pub in probe._pubs.values():
                assert pub.wait_for_all_acked(Duration(seconds=10.0))
            after = time.time_ns()
            hashes = {t: probe.node.get_publishers_info_by_topic(t)[0].topic_type_hash
                      for t in ('/odom', '/cmd_vel', '/pose')}
            assert rec.stop(sig, timeout=20.0) == 0, rec.output()
    with BagReader(bag) as reader:
        assert reader.storage == storage and reader.metadata_version == 9
        topics = reader.topics
        assert {t: i.message_count for t, i in topics.items()} == \
            {'/odom': N, '/cmd_vel': N // 10, '/pose': 1}
        for name in hashes:
            assert topics[name].type_hash == str(hashes[name])
        assert topics['/odom'].qos[0].reliability == 'reliable'
        rows = list(reader.messages(['/odom', '/cmd_vel', '/pose']))
        odoms = [reader.decode('nav_msgs/msg/Odometry', d) for t, _, d in rows if t == '/odom']
        twists = [reader.decode('geometry_msgs/msg/Twist', d) for t, _, d in rows
                  if t == '/cmd_vel']
        poses = [reader.decode('geometry_msgs/msg/PoseStamped', d) for t, _, d in rows
                 if t == '/pose']
    assert all(before <= stamp <= after for _, stamp, _ in rows)
    for i, msg in enumerate(odoms):
        assert msg.header.stamp.sec == 1000 + i
        assert msg.pose.pose.position.x == 0.001 * i
        assert msg.twist.twist.angular.z == -0.002 * i
        assert msg.child_frame_id == 'base_link'
    assert [m.linear.x for m in twists] == [0.01 * i for i in range(0, N, 10)]
    assert poses[0].pose.position.y == 4.5
    if storage == 'mcap':  # publish_time: the sender's source timestamp, before the receipt
        from mcap.reader import make_reader
        with next(bag.glob('*.mcap')).open('rb') as stream:
            times = [(m.publish_time, m.log_time) for _, _, m in
                     make_reader(stream).iter_messages()]
        assert all(before <= p <= log <= after for p, log in times), times[:3]
        assert sum(p < log for p, log in times) == len(times)


@pytest.mark.dds
def test_the_stop_takes_what_arrived_before_it_and_nothing_after(tmp_path):
    """
    The recorder's drain at a stop writes every queued message received up to the stop only.

    The recorder runs in the test and is not spun: what the probe sends waits in its queue, as
    it does when a signal ends the spin. Acknowledged means in that queue.
    """
    with rosproc.allocate_domain() as lease, rosproc.Probe(lease.domain_id) as probe:
        writer = BagWriter(tmp_path / 'bag')
        writer.open()
        recorder = Recorder(writer, ['/odom'], {'/odom': 'nav_msgs/msg/Odometry'},
                            max_messages=None, context=probe.context)
        try:
            probe.wait_for_subscriber('/odom', Odometry)
            pub = probe.publisher('/odom', Odometry, rosproc.COLLECT)
            for i in range(N):
                pub.publish(_odom(i))
            assert pub.wait_for_all_acked(Duration(seconds=10.0))
            recorder.cutoff_ns = time.time_ns()  # the stop
            for i in range(N, N + 20):  # a publisher that keeps sending
                pub.publish(_odom(i))
            assert pub.wait_for_all_acked(Duration(seconds=10.0))
            assert recorder.drain() and not recorder.drain()
        finally:
            recorder.destroy_node()
            writer.close()
    assert recorder.after_cutoff >= 1
    with BagReader(tmp_path / 'bag') as reader:
        seconds = [reader.decode('nav_msgs/msg/Odometry', data).header.stamp.sec
                   for _, _, data in reader.messages(['/odom'])]
    assert seconds == [1000 + i for i in range(N)]


@pytest.mark.dds
@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_record_killed_loses_at_most_the_last_second(tmp_path, storage):
    """A real SIGKILL of record: recover gets every message sent up to 1 s before the kill."""
    from robodyn_ros.bag import BagInterruptedError
    from robodyn_ros.bag.recover import recover
    bag = tmp_path / 'bag'
    sent: list[int] = []  # wall clock [ns] at which message i was published
    with rosproc.allocate_domain() as lease, rosproc.Probe(lease.domain_id) as probe:
        with _record(lease.domain_id, bag, '--storage', storage, 'odom',
                     '--type', 'odom:=nav_msgs/msg/Odometry') as rec:
            pub = probe.publisher('/odom', Odometry, rosproc.COLLECT)
            probe.wait_for_subscriber('/odom', Odometry)
            end = time.monotonic() + 2.5
            while time.monotonic() < end:
                pub.publish(_odom(len(sent)))
                sent.append(time.time_ns())
                probe.spin_for(0.01)
            rec.proc.kill()
            killed_at = time.time_ns()
            assert rec.wait(10.0) == -signal.SIGKILL
    with pytest.raises(BagInterruptedError):
        BagReader(bag).open()
    result = recover(bag)
    with BagReader(result.output) as reader:
        xs = [reader.decode('nav_msgs/msg/Odometry', d).pose.pose.position.x
              for _, _, d in reader.messages(['/odom'])]
    due = sum(t <= killed_at - 1_000_000_000 for t in sent)
    assert due > 50
    assert len(xs) >= due, (len(xs), due, len(sent))
    assert xs == [0.001 * i for i in range(len(xs))]  # in order, none missing, none changed


@pytest.mark.dds
def test_record_stops_by_count_and_duration(tmp_path):
    with rosproc.allocate_domain() as lease, rosproc.Probe(lease.domain_id) as probe:
        with _record(lease.domain_id, tmp_path / 'count', 'odom', '--max-messages', '50',
                     '--type', 'odom:=nav_msgs/msg/Odometry') as rec:
            pub = probe.publisher('/odom', Odometry, rosproc.COLLECT)
            probe.wait_for_subscriber('/odom', Odometry)
            for i in range(120):
                pub.publish(_odom(i))
            assert rec.wait(20.0) == 0, rec.output()
        with _record(lease.domain_id, tmp_path / 'timed', 'odom', '--duration', '0.5') as rec:
            assert rec.wait(20.0) == 0, rec.output()
            assert 'no publisher yet' not in rec.output()
    with BagReader(tmp_path / 'count') as reader:
        xs = [reader.decode('nav_msgs/msg/Odometry', d).pose.pose.position.x
              for _, _, d in reader.messages(['/odom'])]
    assert xs == [0.001 * i for i in range(50)]
    with BagReader(tmp_path / 'timed') as reader:
        assert reader.topics == {}


@pytest.mark.dds
def test_record_errors(tmp_path):
    with rosproc.allocate_domain() as lease:
        domain = lease.domain_id
        existing = tmp_path / 'existing'
        existing.mkdir()
        (existing / 'keep.txt').write_text('precious')
        env = rosproc.ros_env(domain)
        run = subprocess.run([rosproc.exe_path('record'), '-o', str(existing)], env=env,
                             capture_output=True, text=True, timeout=60)
        assert run.returncode == 2 and 'exists already' in run.stderr
        assert 'Traceback' not in run.stderr
        assert (existing / 'keep.txt').read_text() == 'precious'
        blocker = tmp_path / 'file'
        blocker.write_text('')
        run = subprocess.run([rosproc.exe_path('record'), '-o', str(blocker / 'bag')], env=env,
                             capture_output=True, text=True, timeout=60)
        assert run.returncode == 1 and 'cannot create bag' in run.stderr
        assert run.stderr.count('\n') == 1
        run = subprocess.run([rosproc.exe_path('record'), '--type', 'odom:=no_pkg/msg/X',
                              '-o', str(tmp_path / 'x')], env=env, capture_output=True,
                             text=True, timeout=60)
        assert run.returncode == 2 and 'not installed' in run.stderr
        assert not (tmp_path / 'x').exists()
        run = subprocess.run([rosproc.exe_path('record'), '-o', str(tmp_path / 'y'),
                              '--ros-args', '-p', 'no_value'], env=env, capture_output=True,
                             text=True, timeout=60)
        assert run.returncode == 2 and 'invalid --ros-args' in run.stderr, run.stderr
        assert 'Traceback' not in run.stderr
        assert not (tmp_path / 'y').exists()  # no half-made bag to block the next attempt


@pytest.mark.dds
@pytest.mark.parametrize('storage, reason', [('mcap', 'File too large'),
                                             ('sqlite3', 'disk I/O error')])
def test_record_full_disk(tmp_path, storage, reason):
    """A file-size limit (as a full disk): one error line, exit 1, no traceback."""
    bag = tmp_path / 'full'
    with rosproc.allocate_domain() as lease, rosproc.Probe(lease.domain_id) as probe:
        rec = rosproc.RosProcess(
            lease.domain_id, '/bin/bash',
            args=['-c', 'ulimit -f 256; exec "$0" "$@"', rosproc.exe_path('record'),
                  '-o', str(bag), '-s', storage, 'odom',
                  '--type', 'odom:=nav_msgs/msg/Odometry'])
        with rec:
            rec.wait_for_output('recording')
            pub = probe.publisher('/odom', Odometry, rosproc.COLLECT)
            probe.wait_for_subscriber('/odom', Odometry)
            deadline = time.monotonic() + 30.0
            i = 0
            while rec.returncode is None and time.monotonic() < deadline:
                pub.publish(_odom(i))
                i += 1
                if i % 200 == 0:
                    probe.spin_for(0.01)
            code = rec.wait(20.0)
            output = rec.output()
    assert code == 1, output
    errors = [line for line in output.splitlines() if 'error' in line]
    assert len(errors) == 1 and reason in errors[0], output
    assert 'Traceback' not in output


@pytest.mark.dds
def test_record_use_sim_time(tmp_path):
    """With --use-sim-time each message carries the /clock time of its receipt."""
    from rosgraph_msgs.msg import Clock
    bag = tmp_path / 'sim'
    with rosproc.allocate_domain() as lease, rosproc.Probe(lease.domain_id) as probe:
        with _record(lease.domain_id, bag, 'odom', '--use-sim-time',
                     '--type', 'odom:=nav_msgs/msg/Odometry') as rec:
            clock_pub = probe.publisher('/clock', Clock, rosproc.COLLECT)
            odom_pub = probe.publisher('/odom', Odometry, rosproc.COLLECT)
            probe.wait_for_subscriber('/clock', Clock)
            probe.wait_for_subscriber('/odom', Odometry)
            assert clock_pub is probe.publisher('/clock', Clock)
            for sec in (500, 501, 502):
                clock = Clock()
                clock.clock.sec = sec
                # /clock is a best-effort subscription: repeat it, as a clock publisher does.
                probe.publish_for('/clock', clock, 1.5 if sec == 500 else 0.3, period=0.05)
                odom_pub.publish(_odom(sec))
                assert odom_pub.wait_for_all_acked(Duration(seconds=10.0))
                probe.spin_for(0.3)
            assert rec.stop(signal.SIGINT, timeout=20.0) == 0, rec.output()
    with BagReader(bag) as reader:
        stamps = [t for _, t, _ in reader.messages(['/odom'])]
    assert stamps == [500 * 10**9, 501 * 10**9, 502 * 10**9]
