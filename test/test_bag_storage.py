"""
Bag layer: round trips, what real rosbag2 wrote, and one clear error per broken bag.

Covers both storages, old metadata versions and Humble schemas, lone storage files, storage
detection from content, and the writer's refusal to lose an existing bag.

Messages are serialised by rclpy (what the recorder writes) and compared field by field after
decoding, never as raw CDR bytes.
"""

import errno
import os
from pathlib import Path
import shutil
import sqlite3
import struct

from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
import pytest
from rclpy.serialization import serialize_message
from robodyn_ros.bag import (
    BagExistsError, BagFormatError, BagNotFoundError, BagReader, BagWriteError, BagWriter,
    detect_storage, QosSpec, STORAGES, TopicNotFoundError, TopicTypeError,
    UnsupportedSerializationError)
from robodyn_ros.bag.typestore import type_hash
from rosproc import import_optional
import yaml

BEST_EFFORT = QosSpec(history='keep_last', depth=5, reliability='best_effort',
                      durability='volatile', deadline_ns=1_500_000_000)


def _odom(i: int) -> Odometry:
    msg = Odometry()
    msg.header.stamp.sec = 100 + i
    msg.header.stamp.nanosec = 7 * i
    msg.header.frame_id = 'odom'
    msg.child_frame_id = 'base_link'
    msg.pose.pose.position.x = 0.1 * i
    msg.pose.pose.position.y = -0.2 * i
    msg.pose.pose.orientation.w = 1.0
    msg.pose.covariance[0] = 0.5 + i
    msg.twist.twist.angular.z = 0.01 * i
    return msg


def _twist(i: int) -> Twist:
    msg = Twist()
    msg.linear.x = 0.25 * i
    msg.angular.z = -0.5 * i
    return msg


def _write(path: Path, storage: str, n: int = 20) -> None:
    with BagWriter(path, storage=storage) as writer:
        writer.add_topic('/odom', 'nav_msgs/msg/Odometry', qos=[QosSpec()])
        writer.add_topic('/cmd_vel', 'geometry_msgs/msg/Twist', qos=[BEST_EFFORT])
        for i in range(n):
            writer.write('/cmd_vel', 1_000 + 10 * i, serialize_message(_twist(i)))
            writer.write('/odom', 1_005 + 10 * i, serialize_message(_odom(i)))


@pytest.mark.parametrize('storage', STORAGES)
def test_round_trip(tmp_path, storage):
    bag = tmp_path / 'bag'
    _write(bag, storage)
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 9
    assert meta['storage_identifier'] == storage
    with BagReader(bag) as reader:
        assert reader.storage == storage
        assert reader.metadata_version == 9
        odom = reader.topic('odom', ['nav_msgs/msg/Odometry'])
        assert odom.message_count == 20
        assert odom.type_hash == type_hash('nav_msgs/msg/Odometry')
        assert odom.qos == (QosSpec(),)
        assert reader.topic('/cmd_vel').qos == (BEST_EFFORT,)
        seen = list(reader.messages(['/odom', '/cmd_vel']))
    assert [t for _, t, _ in seen] == sorted(t for _, t, _ in seen)
    odoms = [(t, d) for topic, t, d in seen if topic == '/odom']
    twists = [(t, d) for topic, t, d in seen if topic == '/cmd_vel']
    assert len(odoms) == len(twists) == 20
    with BagReader(bag) as reader:
        for i, (t, data) in enumerate(odoms):
            msg = reader.decode('nav_msgs/msg/Odometry', data)
            assert t == 1_005 + 10 * i
            assert msg.header.stamp.sec == 100 + i and msg.header.stamp.nanosec == 7 * i
            assert msg.child_frame_id == 'base_link'
            assert msg.pose.pose.position.x == 0.1 * i
            assert msg.pose.pose.position.y == -0.2 * i
            assert msg.pose.covariance[0] == 0.5 + i
            assert msg.twist.twist.angular.z == 0.01 * i
        for i, (_, data) in enumerate(twists):
            msg = reader.decode('geometry_msgs/msg/Twist', data)
            assert (msg.linear.x, msg.angular.z) == (0.25 * i, -0.5 * i)


def test_independent_mcap_reader(tmp_path):
    bag = tmp_path / 'bag'
    _write(bag, 'mcap')
    reader2 = import_optional('mcap_ros2.reader', 'mcap-ros2-support')
    decoded = list(reader2.read_ros2_messages(str(bag / 'bag.mcap'), topics=['/odom']))
    assert len(decoded) == 20
    for i, item in enumerate(decoded):
        assert item.schema.name == 'nav_msgs/msg/Odometry'
        assert item.log_time_ns == 1_005 + 10 * i
        assert item.ros_msg.pose.pose.position.x == 0.1 * i
        assert item.ros_msg.child_frame_id == 'base_link'


@pytest.mark.parametrize('storage', STORAGES)
def test_lone_storage_file_any_name(tmp_path, storage):
    bag = tmp_path / 'bag'
    _write(bag, storage)
    lone = tmp_path / 'recording.bin'
    suffix = '.mcap' if storage == 'mcap' else '.db3'
    shutil.copy(bag / f'bag{suffix}', lone)
    assert detect_storage(lone) == storage
    with BagReader(lone) as reader:
        assert reader.storage == storage
        assert reader.topic('/odom').message_count == 20
        assert len(list(reader.messages(['/odom']))) == 20
    # A directory without metadata.yaml: the storage files are found by content.
    (bag / 'metadata.yaml').unlink()
    with BagReader(bag) as reader:
        assert len(list(reader.messages(['/odom', '/cmd_vel']))) == 40
        assert any('no metadata.yaml' in w for w in reader.warnings)


def test_storage_from_content_not_names(tmp_path):
    """Metadata says sqlite3 and the file is named .db3, but it is mcap: it still reads."""
    bag = tmp_path / 'bag'
    _write(bag, 'mcap')
    (bag / 'bag.mcap').rename(bag / 'bag.db3')
    meta_path = bag / 'metadata.yaml'
    meta = yaml.safe_load(meta_path.read_text())
    info = meta['rosbag2_bagfile_information']
    info['storage_identifier'] = 'sqlite3'
    info['relative_file_paths'] = ['bag.db3']
    meta_path.write_text(yaml.safe_dump(meta))
    with BagReader(bag) as reader:
        assert reader.storage == 'mcap'
        assert len(list(reader.messages(['/odom']))) == 20
        assert any("names storage 'sqlite3'" in w for w in reader.warnings)


def test_metadata_promising_messages_the_storage_lacks(tmp_path):
    bag = tmp_path / 'bag'
    with BagWriter(bag, storage='mcap') as writer:
        writer.add_topic('/odom', 'nav_msgs/msg/Odometry')
    meta_path = bag / 'metadata.yaml'
    meta = yaml.safe_load(meta_path.read_text())
    meta['rosbag2_bagfile_information']['topics_with_message_count'][0]['message_count'] = 50
    meta_path.write_text(yaml.safe_dump(meta))
    with pytest.raises(BagFormatError, match='lists 50 messages on /odom but'):
        BagReader(bag).open()


METADATA_VERSIONS = list(range(4, 10))
"""Every metadata version the reader claims (doc of robodyn_ros.bag.reader: 4 to 9)."""


def _humble_metadata(version: int, storage_file: str, storage: str) -> dict:
    qos = ('- history: 3\n  depth: 0\n  reliability: 1\n  durability: 2\n  deadline:\n'
           '    sec: 2147483647\n    nsec: 4294967295\n  lifespan:\n    sec: 2147483647\n'
           '    nsec: 4294967295\n  liveliness: 1\n  liveliness_lease_duration:\n'
           '    sec: 2147483647\n    nsec: 4294967295\n  avoid_ros_namespace_conventions: false')
    info = {
        'version': version, 'storage_identifier': storage,
        'relative_file_paths': [storage_file],
        'duration': {'nanoseconds': 190}, 'starting_time': {'nanoseconds_since_epoch': 1005},
        'message_count': 20,
        'topics_with_message_count': [{
            'topic_metadata': {'name': '/odom', 'type': 'nav_msgs/msg/Odometry',
                               'serialization_format': 'cdr', 'offered_qos_profiles': qos},
            'message_count': 20}],
        'compression_format': '', 'compression_mode': '',
    }
    if version >= 5:
        info['files'] = [{'path': storage_file, 'starting_time': {'nanoseconds_since_epoch': 0},
                          'duration': {'nanoseconds': 190}, 'message_count': 20}]
    if version >= 6:
        info['custom_data'] = None
    if version >= 8:  # as rosbags writes 8 and 9: the distro and (here empty) type hashes
        info['ros_distro'] = 'jazzy'
        info['topics_with_message_count'][0]['topic_metadata']['type_description_hash'] = ''
    if version >= 9:  # the same profile as a list of mappings with policy names
        never = {'sec': 2147483647, 'nsec': 4294967295}
        info['topics_with_message_count'][0]['topic_metadata']['offered_qos_profiles'] = [{
            'history': 'unknown', 'depth': 0, 'reliability': 'reliable',
            'durability': 'volatile', 'deadline': never, 'lifespan': never,
            'liveliness': 'automatic', 'liveliness_lease_duration': never,
            'avoid_ros_namespace_conventions': False}]
    return {'rosbag2_bagfile_information': info}


@pytest.mark.parametrize('version', METADATA_VERSIONS)
def test_humble_sqlite3_without_definitions(tmp_path, version):
    """A db3 with the Humble schema (no message_definitions table, no type hashes)."""
    bag = tmp_path / 'humble'
    bag.mkdir()
    db = sqlite3.connect(bag / 'humble_0.db3')
    db.executescript(
        'CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL, '
        'serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL);'
        'CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL, '
        'timestamp INTEGER NOT NULL, data BLOB NOT NULL);')
    db.execute('INSERT INTO topics VALUES (1, "/odom", "nav_msgs/msg/Odometry", "cdr", "")')
    for i in range(20):
        db.execute('INSERT INTO messages(topic_id, timestamp, data) VALUES (1, ?, ?)',
                   (1_005 + 10 * i, serialize_message(_odom(i))))
    db.commit()
    db.close()
    (bag / 'metadata.yaml').write_text(
        yaml.safe_dump(_humble_metadata(version, 'humble_0.db3', 'sqlite3')))
    with BagReader(bag) as reader:
        assert reader.metadata_version == version
        info = reader.topic('/odom', ['nav_msgs/msg/Odometry'])
        assert info.qos[0].reliability == 'reliable' and info.qos[0].durability == 'volatile'
        assert info.qos[0].liveliness == 'automatic'
        xs = [reader.decode(info.msgtype, d).pose.pose.position.x
              for _, _, d in reader.messages(['/odom'])]
    assert xs == [0.1 * i for i in range(20)]


@pytest.mark.parametrize('version', METADATA_VERSIONS)
def test_old_metadata_over_mcap(tmp_path, version):
    bag = tmp_path / 'bag'
    _write(bag, 'mcap')
    (bag / 'metadata.yaml').write_text(
        yaml.safe_dump(_humble_metadata(version, 'bag.mcap', 'mcap')))
    with BagReader(bag) as reader:
        assert reader.metadata_version == version
        xs = [reader.decode('nav_msgs/msg/Odometry', d).pose.pose.position.x
              for _, _, d in reader.messages(['/odom'])]
    assert xs == [0.1 * i for i in range(20)]


def test_file_compressed_bag(tmp_path):
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
    from robodyn_ros.bag.typestore import TYPESTORE
    bag = tmp_path / 'zbag'
    writer = Writer(bag, version=9, storage_plugin=StoragePlugin.SQLITE3)
    writer.set_compression(CompressionMode.FILE, CompressionFormat.ZSTD)
    writer.open()
    conn = writer.add_connection('/cmd_vel', 'geometry_msgs/msg/Twist', typestore=TYPESTORE)
    for i in range(5):
        writer.write(conn, 10 + i, serialize_message(_twist(i)))
    writer.close()
    assert any(p.suffix == '.zstd' for p in bag.iterdir())
    with BagReader(bag) as reader:
        values = [reader.decode('geometry_msgs/msg/Twist', d).linear.x
                  for _, _, d in reader.messages(['/cmd_vel'])]
    assert values == [0.25 * i for i in range(5)]


# --- broken bags: one clear error each ----------------------------------------------------


def _single_line(err: BaseException) -> str:
    text = str(err)
    assert text and '\n' not in text and 'Traceback' not in text
    return text


def test_missing_path(tmp_path):
    with pytest.raises(BagNotFoundError) as info:
        BagReader(tmp_path / 'nope').open()
    assert 'does not exist' in _single_line(info.value)


def test_missing_storage_file(tmp_path):
    bag = tmp_path / 'bag'
    _write(bag, 'sqlite3')
    (bag / 'bag.db3').unlink()
    with pytest.raises(BagNotFoundError) as info:
        BagReader(bag).open()
    assert 'bag.db3' in _single_line(info.value)


def test_empty_directory(tmp_path):
    with pytest.raises(BagNotFoundError):
        BagReader(tmp_path).open()


def _assert_reading_fails_as_corrupt(bag: Path) -> None:
    """Assert that reading every message ends in one 'corrupt' error, not fewer messages."""
    with pytest.raises(BagFormatError) as info:
        with BagReader(bag) as reader:
            list(reader.messages(['/odom', '/cmd_vel']))
    assert 'corrupt' in _single_line(info.value)


@pytest.mark.parametrize('storage', STORAGES)
@pytest.mark.parametrize('cut', [0.5, 0.97])
def test_truncated_storage(tmp_path, storage, cut):
    bag = tmp_path / 'bag'
    _write(bag, storage, n=200)
    file = bag / ('bag.mcap' if storage == 'mcap' else 'bag.db3')
    size = file.stat().st_size
    with file.open('r+b') as stream:
        stream.truncate(int(size * cut))
    _assert_reading_fails_as_corrupt(bag)


def test_garbage_storage(tmp_path):
    bag = tmp_path / 'bag'
    _write(bag, 'mcap')
    (bag / 'bag.mcap').write_bytes(os.urandom(4096))
    with pytest.raises(BagFormatError) as info:
        BagReader(bag).open()
    assert 'not an mcap or sqlite3' in _single_line(info.value)


@pytest.mark.parametrize('storage, start, stop', [
    ('mcap', -200, -40),  # the summary: chunk indexes and statistics
    ('mcap', 100, 3000),  # records of the data section
    ('sqlite3', 100, 3000),  # the database header and schema pages
])
def test_corrupt_storage(tmp_path, storage, start, stop):
    """Flipped bytes in the storage structure are one error, never silently fewer messages."""
    bag = tmp_path / 'bag'
    _write(bag, storage, n=50)
    file = bag / ('bag.mcap' if storage == 'mcap' else 'bag.db3')
    data = bytearray(file.read_bytes())
    for offset in range(start % len(data), stop % len(data)):
        data[offset] ^= 0xFF
    file.write_bytes(bytes(data))
    _assert_reading_fails_as_corrupt(bag)


def test_bad_metadata_yaml(tmp_path):
    bag = tmp_path / 'bag'
    _write(bag, 'mcap')
    (bag / 'metadata.yaml').write_text('rosbag2_bagfile_information: [unclosed\n')
    with pytest.raises(BagFormatError) as info:
        BagReader(bag).open()
    assert 'not valid YAML' in _single_line(info.value)


def test_unsupported_serialisation(tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from robodyn_ros.bag.typestore import TYPESTORE
    bag = tmp_path / 'bag'
    writer = Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    conn = writer.add_connection('/cmd_vel', 'geometry_msgs/msg/Twist', typestore=TYPESTORE,
                                 serialization_format='json')
    writer.write(conn, 1, b'{"linear": {}}')
    writer.close()
    with BagReader(bag) as reader:
        with pytest.raises(UnsupportedSerializationError) as info:
            reader.topic('/cmd_vel')
    assert "'json'" in _single_line(info.value)


def test_serialisation_named_only_in_metadata(tmp_path):
    """CDR in the mcap but json in metadata.yaml: refused, not decoded as CDR regardless."""
    bag = tmp_path / 'bag'
    _write(bag, 'mcap')
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())
    for item in meta['rosbag2_bagfile_information']['topics_with_message_count']:
        if item['topic_metadata']['name'] == '/odom':
            item['topic_metadata']['serialization_format'] = 'json'
    (bag / 'metadata.yaml').write_text(yaml.safe_dump(meta))
    with BagReader(bag) as reader:
        assert reader.topic('/cmd_vel').serialization_format == 'cdr'
        with pytest.raises(UnsupportedSerializationError) as info:
            reader.topic('/odom')
    assert "'cdr, json'; only cdr is supported" in _single_line(info.value)


def test_missing_topic_lists_present(tmp_path):
    bag = tmp_path / 'bag'
    _write(bag, 'mcap')
    with BagReader(bag) as reader:
        with pytest.raises(TopicNotFoundError) as info:
            reader.topic('/wheel_speeds')
    text = _single_line(info.value)
    assert '/odom (nav_msgs/msg/Odometry, 20)' in text and '/cmd_vel' in text


def test_wrong_type(tmp_path):
    bag = tmp_path / 'bag'
    _write(bag, 'mcap')
    with BagReader(bag) as reader:
        with pytest.raises(TopicTypeError) as info:
            reader.topic('/cmd_vel', ['geometry_msgs/msg/TwistStamped'])
    assert 'geometry_msgs/msg/Twist' in _single_line(info.value)


def test_undecodable_message(tmp_path):
    bag = tmp_path / 'bag'
    with BagWriter(bag) as writer:
        writer.add_topic('/odom', 'nav_msgs/msg/Odometry')
        writer.write('/odom', 1, serialize_message(TwistStamped())[:10])
    with BagReader(bag) as reader:
        (_, _, data), = reader.messages(['/odom'])
        with pytest.raises(BagFormatError):
            reader.decode('nav_msgs/msg/Odometry', data)


# --- the writer ---------------------------------------------------------------------------


def test_writer_never_overwrites(tmp_path):
    bag = tmp_path / 'bag'
    _write(bag, 'mcap', n=3)
    before = sorted((p.name, p.stat().st_size) for p in bag.iterdir())
    with pytest.raises(BagExistsError):
        BagWriter(bag)
    assert sorted((p.name, p.stat().st_size) for p in bag.iterdir()) == before


def _overwriting_writer(tmp_path: Path) -> tuple[Path, BagWriter]:
    """Write a 3-message mcap bag, then open an overwriting sqlite3 writer on it (1 message)."""
    bag = tmp_path / 'bag'
    _write(bag, 'mcap', n=3)
    writer = BagWriter(bag, storage='sqlite3', overwrite=True)
    writer.open()
    writer.add_topic('/cmd_vel', 'geometry_msgs/msg/Twist')
    writer.write('/cmd_vel', 5, serialize_message(_twist(1)))
    return bag, writer


def test_overwrite_replaces_only_on_close(tmp_path):
    bag, writer = _overwriting_writer(tmp_path)
    with BagReader(bag) as reader:  # the old bag is intact while the new one is written
        assert reader.storage == 'mcap' and reader.topic('/odom').message_count == 3
    writer.close()
    with BagReader(bag) as reader:
        assert reader.storage == 'sqlite3'
        assert set(reader.topics) == {'/cmd_vel'}
    assert sorted(p.name for p in tmp_path.iterdir()) == ['bag']


def test_failed_replace_keeps_both_bags(tmp_path, monkeypatch):
    bag, writer = _overwriting_writer(tmp_path)
    real_replace, calls = os.replace, []

    def replace(src, dst):  # the second move (new bag into place) fails
        calls.append((src, dst))
        if len(calls) == 2:
            raise OSError(errno.EXDEV, 'Invalid cross-device link')
        real_replace(src, dst)

    monkeypatch.setattr(os, 'replace', replace)
    with pytest.raises(BagWriteError, match='old bag kept') as info:
        writer.close()
    monkeypatch.undo()
    writer.abort()  # must not remove what close() kept
    with BagReader(bag) as reader:  # the old bag is back in place
        assert reader.storage == 'mcap' and reader.topic('/odom').message_count == 3
    staged = Path(str(info.value).rsplit(' at ', 1)[1])
    with BagReader(staged) as reader:  # and the new one is complete where the message says
        assert reader.storage == 'sqlite3' and reader.topic('/cmd_vel').message_count == 1


def test_unwritable_path(tmp_path):
    blocker = tmp_path / 'file'
    blocker.write_text('not a directory')
    with pytest.raises(BagWriteError) as info:
        BagWriter(blocker / 'bag').open()
    assert 'cannot create bag' in _single_line(info.value)


def test_writer_rejects_unknown_type_and_topic(tmp_path):
    with BagWriter(tmp_path / 'bag') as writer:
        with pytest.raises(BagWriteError):
            writer.add_topic('/x', 'no_pkg/msg/Nothing')
        with pytest.raises(BagWriteError):
            writer.write('/y', 1, b'')


def test_sqlite_header_detection(tmp_path):
    file = tmp_path / 'x'
    file.write_bytes(b'SQLite format 3\x00' + struct.pack('<I', 0) * 10)
    assert detect_storage(file) == 'sqlite3'
    (tmp_path / 'e').write_bytes(b'')
    with pytest.raises(BagFormatError, match='empty'):
        detect_storage(tmp_path / 'e')


def test_lone_mcap_without_definitions(tmp_path):
    """An mcap written by another tool, empty schemas, no metadata.yaml, odd file name."""
    McapWriter = import_optional('mcap.writer', 'mcap').Writer  # noqa: N806
    path = tmp_path / 'foreign.bin'
    with path.open('wb') as stream:
        writer = McapWriter(stream)
        writer.start(profile='ros2', library='test')
        schema = writer.register_schema(name='geometry_msgs/msg/Twist', encoding='ros2msg',
                                        data=b'')
        channel = writer.register_channel(topic='/cmd_vel', message_encoding='cdr',
                                          schema_id=schema)
        for i in range(7):
            writer.add_message(channel_id=channel, log_time=100 + i, publish_time=100 + i,
                               data=serialize_message(_twist(i)))
        writer.finish()
    with BagReader(path) as reader:
        assert reader.storage == 'mcap' and reader.metadata_version is None
        info = reader.topic('/cmd_vel', ['geometry_msgs/msg/Twist'])
        assert info.message_count == 7
        values = [(t, reader.decode(info.msgtype, d).angular.z)
                  for _, t, d in reader.messages(['/cmd_vel'])]
    assert values == [(100 + i, -0.5 * i) for i in range(7)]


def test_fast_dds_joint_states_keep_their_bytes_and_decode(tmp_path):
    """rmw_fastrtps' JointState bytes (4 past what rosbags takes) are stored and decoded."""
    from rosbags.serde import SerdeError
    from robodyn_ros.bag.typestore import TYPESTORE
    from sensor_msgs.msg import JointState
    msg = JointState(name=['wheel_left_joint', 'wheel_right_joint'], position=[0.1, 0.2],
                     velocity=[1.0, 2.0])
    data = serialize_message(msg)  # what the rmw delivers and rosbag2 stores
    with pytest.raises(SerdeError, match='size mismatch'):
        TYPESTORE.deserialize_cdr(data, 'sensor_msgs/msg/JointState')
    with BagWriter(tmp_path / 'js') as writer:
        writer.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
        writer.write('/joint_states', 1, data)
    with BagReader(tmp_path / 'js') as reader:
        (_, _, stored), = reader.messages(['/joint_states'])
        decoded = reader.decode('sensor_msgs/msg/JointState', stored)
    assert stored == bytes(data)  # parity: the bytes as delivered
    assert decoded.name == msg.name and list(decoded.position) == [0.1, 0.2]
    assert list(decoded.velocity) == [1.0, 2.0] and len(decoded.effort) == 0
