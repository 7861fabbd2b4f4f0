"""
Crash-safe writing, Jazzy parity of what the writer puts in a bag, and ``recover``.

The truth is independent of the writer: mcap's own reader (records read raw, and mcap_ros2
decoding), sqlite3 opened directly, and the messages the test itself wrote. Time is the
writer's monotonic clock, replaced by a fake one, so the flush interval is tested without
waiting.
"""

import hashlib
import os
from pathlib import Path
import shutil
import sqlite3
import struct
import subprocess
import sys

from nav_msgs.msg import Odometry
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from robodyn_ros.bag import (
    BagFormatError, BagInterruptedError, BagReader, BagWriter, QosSpec, STORAGES)
from robodyn_ros.bag import writer as writer_module
from robodyn_ros.bag.plugins import FLUSH_INTERVAL
from robodyn_ros.bag.reader import RECORDING_KEY
from robodyn_ros.bag.recover import recover, RECOVERED_FROM_KEY
from robodyn_ros.bag.typestore import type_hash
import yaml

mcap_reader = pytest.importorskip('mcap.reader', reason='mcap (the independent reader) missing')
from mcap.exceptions import EndOfFile, McapError  # noqa: E402, I100 - after the skip
from mcap.records import Chunk, Message  # noqa: E402
from mcap.stream_reader import StreamReader  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
ODOM = 'nav_msgs/msg/Odometry'
BEST_EFFORT = QosSpec(reliability='best_effort', depth=5)


class FakeClock:
    """The writer's ``time.monotonic``, advanced by the test."""

    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


@pytest.fixture
def clock(monkeypatch):
    fake = FakeClock()
    monkeypatch.setattr(writer_module.time, 'monotonic', fake)
    return fake


def _odom(i: int) -> bytes:
    msg = Odometry()
    msg.header.stamp.sec = 10 + i
    msg.header.frame_id = 'odom'
    msg.pose.pose.position.x = 0.5 * i
    msg.twist.twist.angular.z = -0.25 * i
    return serialize_message(msg)


def _storage_file(bag: Path) -> Path:
    return next(p for p in bag.iterdir() if p.suffix in ('.mcap', '.db3'))


def _on_disk(bag: Path) -> list[float]:
    """position.x of every message a second reader sees on disk now (writer still open)."""
    file = _storage_file(bag)
    if file.suffix == '.mcap':
        xs = []
        try:
            for record in StreamReader(str(file)).records:
                if isinstance(record, Message):
                    xs.append(deserialize_message(record.data, Odometry).pose.pose.position.x)
        except (EndOfFile, McapError, struct.error):
            pass  # the end of what reached the disk
        return xs
    uri = f'file:{file}?mode=ro'
    with sqlite3.connect(uri, uri=True) as db:
        rows = db.execute('SELECT data FROM messages ORDER BY id').fetchall()
    db.close()
    return [deserialize_message(bytes(r[0]), Odometry).pose.pose.position.x for r in rows]


@pytest.mark.parametrize('storage', STORAGES)
def test_data_reaches_the_disk_within_the_flush_interval(tmp_path, clock, storage):
    bag = tmp_path / 'bag'
    writer = BagWriter(bag, storage=storage)
    writer.open()
    writer.add_topic('/odom', ODOM)
    for i in range(10):
        writer.write('/odom', 100 + i, _odom(i))
    assert _on_disk(bag) == []  # buffered: less than FLUSH_INTERVAL since open
    clock.now += FLUSH_INTERVAL
    writer.write('/odom', 110, _odom(10))  # the write that finds the interval passed flushes
    assert _on_disk(bag) == [0.5 * i for i in range(11)]
    for i in range(11, 15):
        writer.write('/odom', 100 + i, _odom(i))
    writer.flush()  # not due yet
    assert len(_on_disk(bag)) == 11
    clock.now += FLUSH_INTERVAL
    writer.flush()  # no message arrives, the recorder's loop flushes
    assert _on_disk(bag) == [0.5 * i for i in range(15)]
    writer.close()


@pytest.mark.parametrize('storage', STORAGES)
def test_metadata_at_open_marks_a_recording_and_close_completes_it(tmp_path, storage):
    bag = tmp_path / 'bag'
    writer = BagWriter(bag, storage=storage)
    writer.open()
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['custom_data'] == {RECORDING_KEY: 'in progress'}
    assert meta['relative_file_paths'] == [_storage_file(bag).name]
    writer.add_topic('/odom', ODOM)
    writer.set_custom_data('robodyn_ros.parameters', 'a: 1')
    writer.write('/odom', 5, _odom(0))
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert [t['topic_metadata']['name'] for t in meta['topics_with_message_count']] == ['/odom']
    assert meta['custom_data']['robodyn_ros.parameters'] == 'a: 1'
    with pytest.raises(BagInterruptedError) as info:
        BagReader(bag).open()
    assert f'`recover {bag}`' in str(info.value) and '\n' not in str(info.value)
    writer.close()
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['custom_data'] == {'robodyn_ros.parameters': 'a: 1'}
    assert meta['message_count'] == 1
    with BagReader(bag) as reader:
        assert reader.topic('/odom').message_count == 1


@pytest.mark.parametrize('distro, expected', [(None, 'jazzy'), ('rolling', 'rolling')])
@pytest.mark.parametrize('storage', STORAGES)
def test_ros_distro_from_the_environment(tmp_path, monkeypatch, storage, distro, expected):
    if distro is None:
        monkeypatch.delenv('ROS_DISTRO', raising=False)
    else:
        monkeypatch.setenv('ROS_DISTRO', distro)
    bag = tmp_path / 'bag'
    with BagWriter(bag, storage=storage) as writer:
        writer.add_topic('/odom', ODOM)
        writer.write('/odom', 5, _odom(0))
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['ros_distro'] == expected
    if storage == 'sqlite3':
        with sqlite3.connect(_storage_file(bag)) as db:
            assert db.execute('SELECT ros_distro FROM schema').fetchall() == [(expected,)]
        db.close()


def test_jazzy_parity_read_by_mcap_itself(tmp_path):
    """topic_type_hash in the channel metadata, publish_time = the sender's timestamp."""
    bag = tmp_path / 'bag'
    with BagWriter(bag) as writer:
        writer.add_topic('/odom', ODOM, qos=[BEST_EFFORT])
        for i in range(20):
            writer.write('/odom', 1_000 + i, _odom(i), publish_time_ns=500 + 3 * i)
    with (bag / 'bag.mcap').open('rb') as stream:
        reader = mcap_reader.make_reader(stream)
        summary = reader.get_summary()
        (channel,) = summary.channels.values()
        assert channel.topic == '/odom'
        assert channel.metadata['topic_type_hash'] == type_hash(ODOM)
        qos = yaml.safe_load(channel.metadata['offered_qos_profiles'])
        assert qos[0]['reliability'] == 'best_effort' and qos[0]['depth'] == 5
        assert summary.schemas[channel.schema_id].name == ODOM
        rows = [(m.log_time, m.publish_time) for _, _, m in reader.iter_messages()]
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    assert rows == [(1_000 + i, 500 + 3 * i) for i in range(20)]
    assert 'ros_distro: jazzy' in metadata['rosbag2']['serialized_metadata'] or \
        os.environ.get('ROS_DISTRO')
    mcap_ros2 = pytest.importorskip('mcap_ros2.reader', reason='mcap_ros2 missing')
    decoded = list(mcap_ros2.read_ros2_messages(str(bag / 'bag.mcap')))
    assert [m.ros_msg.pose.pose.position.x for m in decoded] == [0.5 * i for i in range(20)]
    assert [m.publish_time_ns for m in decoded] == [500 + 3 * i for i in range(20)]


def _unclosed_bag(tmp_path: Path, storage: str, clock: FakeClock, n: int = 200,
                  per_flush: int = 7) -> tuple[Path, int]:
    """Copy a bag while its writer is open (what a SIGKILL leaves); return it and the flushed."""
    live = tmp_path / 'live'
    writer = BagWriter(live, storage=storage)
    writer.open()
    writer.add_topic('/odom', ODOM)
    writer.set_custom_data('robodyn_ros.parameters', 'k: v')
    flushed = 0
    for i in range(n):
        if i and i % per_flush == 0:
            clock.now += FLUSH_INTERVAL
            flushed = i + 1  # the write of message i finds the interval passed
        writer.write('/odom', 1_000 + i, _odom(i), publish_time_ns=2_000 + i)
    killed = tmp_path / 'killed'
    shutil.copytree(live, killed)
    writer.close()
    return killed, flushed


@pytest.mark.parametrize('storage', STORAGES)
def test_recover_an_unclosed_bag(tmp_path, clock, storage):
    killed, flushed = _unclosed_bag(tmp_path, storage, clock)
    before = {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in killed.iterdir()}
    result = recover(killed)
    assert result.output == tmp_path / 'killed_recovered'
    assert {p.name: hashlib.sha256(p.read_bytes()).hexdigest()
            for p in killed.iterdir()} == before  # the original is not touched
    assert result.counts == {'/odom': flushed}
    with BagReader(result.output) as reader:
        assert reader.topic('/odom').type_hash == type_hash(ODOM)
        assert reader.custom_data['robodyn_ros.parameters'] == 'k: v'
        assert RECOVERED_FROM_KEY in reader.custom_data
        assert RECORDING_KEY not in reader.custom_data
        rows = list(reader.messages(['/odom']))
    assert [t for _, t, _ in rows] == [1_000 + i for i in range(flushed)]
    assert [deserialize_message(d, Odometry).pose.pose.position.x for _, _, d in rows] == \
        [0.5 * i for i in range(flushed)]


def _stream_messages(file: Path) -> list[tuple[int, int, bytes]]:
    """Return the messages mcap's own streaming reader decodes from a (truncated) file."""
    rows = []
    try:
        for record in StreamReader(str(file), validate_crcs=True).records:
            if isinstance(record, Message):
                rows.append((record.log_time, record.publish_time, record.data))
    except (EndOfFile, McapError, struct.error):
        pass
    return rows


def test_recover_a_truncated_mcap_at_many_offsets(tmp_path, clock):
    """Every complete record is recovered: what mcap's streaming reader reads, no fewer."""
    bag = tmp_path / 'bag'
    with BagWriter(bag) as writer:
        writer.add_topic('/odom', ODOM)
        for i in range(120):
            if i and i % 9 == 0:
                clock.now += FLUSH_INTERVAL  # a chunk per 9 messages
            writer.write('/odom', 1_000 + i, _odom(i), publish_time_ns=5_000 + i)
    data = (bag / 'bag.mcap').read_bytes()
    chunks = sum(isinstance(r, Chunk) for r in StreamReader(str(bag / 'bag.mcap'),
                                                            emit_chunks=True).records)
    assert chunks >= 13
    counts = []
    for k, cut in enumerate(range(20, len(data) + 1, max(1, len(data) // 97))):
        cut_bag = tmp_path / f'cut{k}'
        cut_bag.mkdir()
        (cut_bag / 'cut.mcap').write_bytes(data[:cut])
        expected = _stream_messages(cut_bag / 'cut.mcap')
        if not expected:
            with pytest.raises(BagFormatError):
                BagReader(cut_bag).open()
            continue
        result = recover(cut_bag, tmp_path / f'out{k}')
        with BagReader(result.output) as reader:
            rows = list(reader.messages(['/odom']))
        assert [(t, d) for _, t, d in rows] == [(t, d) for t, _, d in expected], cut
        with (result.output / f'out{k}.mcap').open('rb') as stream:
            published = [m.publish_time for _, _, m in
                         mcap_reader.make_reader(stream).iter_messages()]
        assert published == [p for _, p, _ in expected]
        counts.append(len(rows))
    assert counts == sorted(counts) and counts[-1] == 120 and len(set(counts)) >= 10


def _recover_cli(*args):
    return subprocess.run([sys.executable, '-m', 'robodyn_ros.cli.recover', *map(str, args)],
                          capture_output=True, text=True, cwd=REPO, timeout=120)


def _replay_cli(prog, *args):
    return subprocess.run([sys.executable, '-m', f'robodyn_ros.cli.{prog}', *map(str, args)],
                          capture_output=True, text=True, cwd=REPO, timeout=120)


def test_recover_cli_and_the_tools_naming_it(tmp_path, clock):
    killed, flushed = _unclosed_bag(tmp_path, 'mcap', clock)
    for prog in ('regress', 'replay', 'plot'):
        extra = ['-o', tmp_path / 'x.png'] if prog == 'plot' else []
        run = _replay_cli(prog, killed, *extra)
        assert run.returncode == 2, run
        assert run.stderr.count('\n') == 1 and f'`recover {killed}`' in run.stderr, run.stderr
    run = _recover_cli(killed)
    assert run.returncode == 0, run.stderr
    assert f'recovered {flushed} messages (/odom {flushed})' in run.stdout
    assert (tmp_path / 'killed_recovered' / 'metadata.yaml').exists()
    run = _recover_cli(killed)  # the output exists now
    assert run.returncode == 2 and '--overwrite' in run.stderr
    run = _recover_cli(killed, '-o', tmp_path / 'r2', '--in-place')
    assert run.returncode == 2
    run = _recover_cli(tmp_path / 'nothing')
    assert run.returncode == 2 and run.stderr.startswith('recover: error:')
    run = _recover_cli(killed, '--in-place')
    assert run.returncode == 0, run.stderr
    with BagReader(killed) as reader:
        assert reader.topic('/odom').message_count == flushed


def test_recover_keeps_a_torn_sqlite3_commit_out(tmp_path):
    """A journal left by a commit cut short is rolled back on a copy: the last commit stands."""
    bag = tmp_path / 'bag'
    with BagWriter(bag, storage='sqlite3') as writer:
        writer.add_topic('/odom', ODOM)
        for i in range(30):
            writer.write('/odom', 1_000 + i, _odom(i))
    killed = tmp_path / 'killed'
    shutil.copytree(bag, killed)
    db_file = killed / 'bag.db3'
    # A transaction that dies after changing pages on disk: sqlite's own journal, hot.
    db = sqlite3.connect(db_file)
    db.execute('PRAGMA journal_mode=DELETE')
    db.execute('PRAGMA cache_size=1')  # spill changed pages to the file before the commit
    db.execute('BEGIN')
    for i in range(500):
        db.execute('INSERT INTO messages (topic_id, timestamp, data) VALUES (1, ?, ?)',
                   (5_000 + i, b'\x00' * 4096))
    journal = killed / 'bag.db3-journal'
    assert journal.exists() and journal.stat().st_size > 0
    shutil.copy2(db_file, tmp_path / 'torn.db3')
    shutil.copy2(journal, tmp_path / 'torn.db3-journal')
    db.rollback()
    db.close()
    shutil.copy2(tmp_path / 'torn.db3', db_file)
    shutil.copy2(tmp_path / 'torn.db3-journal', journal)
    with pytest.raises(BagInterruptedError) as info:
        BagReader(killed).open()
    assert 'recover' in str(info.value)
    result = recover(killed)
    assert result.counts == {'/odom': 30}
    with BagReader(result.output) as reader:
        xs = [deserialize_message(d, Odometry).pose.pose.position.x
              for _, _, d in reader.messages(['/odom'])]
    assert xs == [0.5 * i for i in range(30)]


def test_directory_with_an_empty_mcap_names_it(tmp_path):
    (tmp_path / 'bag').mkdir()
    (tmp_path / 'bag' / 'bag_0.mcap').write_bytes(b'')
    with pytest.raises(BagFormatError) as info:
        BagReader(tmp_path / 'bag').open()
    assert 'bag_0.mcap is empty (0 bytes)' in str(info.value)
