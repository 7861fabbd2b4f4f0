"""
Writing rosbag2 bags the way Jazzy's rosbag2 does, on top of rosbags.

Metadata version 9, mcap by default (sqlite3 on request), message definitions and RIHS01 type
hashes from the rosbags Jazzy typestore, the offered QoS profiles of each topic and the receive
timestamp of each message.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
import contextlib
import os
from pathlib import Path
import shutil
import sqlite3
import tempfile
from types import TracebackType

from robodyn_ros.bag.errors import BagExistsError, BagWriteError, one_line
from robodyn_ros.bag.qos import qos_to_rosbags, QosSpec
from robodyn_ros.bag.reader import METADATA_VERSION
from robodyn_ros.bag.typestore import knows_type, TYPESTORE
from rosbags.interfaces import Connection
from rosbags.rosbag2 import (
    CompressionFormat, CompressionMode, StoragePlugin, Writer, WriterError)

STORAGES = ('mcap', 'sqlite3')
"""Storage plugins the writer offers; ``mcap`` is Jazzy's default."""


@contextlib.contextmanager
def _refused_write(what: str, after: str = '') -> Iterator[None]:
    """
    Turn a write the disk refuses into one ``BagWriteError``: ``{what}: {reason}{after}``.

    The OS raises for mcap files, the sqlite3 module for sqlite3 bags (a full disk is
    ``sqlite3.OperationalError: disk I/O error`` there, not an OSError).
    """
    try:
        yield
    except (OSError, sqlite3.Error) as err:
        reason = err.strerror if isinstance(err, OSError) and err.strerror else one_line(err)
        raise BagWriteError(f'{what}: {reason}{after}') from None


class BagWriter:
    """
    Write a new rosbag2 bag the way Jazzy's rosbag2 does (metadata version 9).

    Messages are serialised CDR bytes (from ``rclpy.serialization.serialize_message`` or
    :func:`serialize`); ``write`` takes the receive timestamp in nanoseconds.
    """

    def __init__(self, path: str | os.PathLike[str], *, storage: str = 'mcap',
                 overwrite: bool = False, compress: bool = False) -> None:
        """
        Check the target; nothing is created before :meth:`open`.

        :param path: The bag directory to create.
        :param storage: ``'mcap'`` (default) or ``'sqlite3'``.
        :param overwrite: Replace an existing bag (only once the new one is closed).
        :param compress: zstd: mcap chunks (what Jazzy's ``--storage-preset-profile zstd_fast``
            writes), or each message of a sqlite3 bag (``--compression-mode message``).

        :raises BagExistsError: ``path`` exists and ``overwrite`` is false.
        :raises BagWriteError: Unknown storage.

        """
        if storage not in STORAGES:
            raise BagWriteError(f'unknown storage {storage!r}; choose {" or ".join(STORAGES)}')
        self.path = Path(path)
        self.storage = storage
        self.overwrite = overwrite
        self.compress = compress
        if self.path.exists() and not overwrite:
            raise BagExistsError(f'{self.path} exists already, not overwriting')
        self._writer: Writer | None = None
        self._staging: Path | None = None
        self._connections: dict[str, Connection] = {}
        self.counts: dict[str, int] = {}

    def open(self) -> None:  # noqa: A003 - the rosbags vocabulary
        """
        Create the bag directory and its storage file.

        :raises BagExistsError: The path appeared meanwhile and overwriting is off.
        :raises BagWriteError: The path cannot be created.

        """
        target = self.path
        if self.path.exists():
            if not self.overwrite:
                raise BagExistsError(f'{self.path} exists already, not overwriting')
            try:
                self._staging = Path(tempfile.mkdtemp(
                    prefix=f'.{self.path.name}.partial-', dir=self.path.parent))
            except OSError as err:
                raise BagWriteError(f'cannot create bag {self.path}: {err.strerror}') from None
            target = self._staging / self.path.name
        plugin = StoragePlugin.MCAP if self.storage == 'mcap' else StoragePlugin.SQLITE3
        try:
            with _refused_write(f'cannot create bag {self.path}'):
                self._writer = Writer(target, version=METADATA_VERSION, storage_plugin=plugin)
                if self.compress:
                    self._writer.set_compression(
                        CompressionMode.STORAGE if self.storage == 'mcap'
                        else CompressionMode.MESSAGE, CompressionFormat.ZSTD)
                self._writer.open()
        except WriterError as err:
            raise BagExistsError(one_line(err)) from None
        except BagWriteError:
            self._writer = None
            raise

    def add_topic(self, topic: str, msgtype: str, *, qos: Sequence[QosSpec] = ()) -> None:
        """
        Register a topic with its Jazzy message definition, type hash and offered QoS.

        :raises BagWriteError: Bag not open, unknown message type or topic added twice.

        """
        writer = self._require_open()
        if topic in self._connections:
            raise BagWriteError(f'topic {topic} added twice to {self.path}')
        if not knows_type(msgtype):
            raise BagWriteError(f'message type {msgtype} is not a ROS 2 Jazzy type known here')
        with _refused_write(f'cannot write bag {self.path}'):
            self._connections[topic] = writer.add_connection(
                topic, msgtype, typestore=TYPESTORE,
                offered_qos_profiles=[qos_to_rosbags(q) for q in qos])
        self.counts[topic] = 0

    def set_custom_data(self, key: str, value: str) -> None:
        """Store a string in the metadata's ``custom_data`` (written on close)."""
        self._require_open().set_custom_data(key, str(value))

    knows_type = staticmethod(knows_type)

    def has_topic(self, topic: str) -> bool:
        """Tell whether a topic is registered."""
        return topic in self._connections

    def write(self, topic: str, timestamp_ns: int, data: bytes | memoryview) -> None:
        """
        Append one serialised message received at ``timestamp_ns``.

        :raises BagWriteError: Bag not open, topic not registered, or the disk refused the write.

        """
        writer = self._require_open()
        conn = self._connections.get(topic)
        if conn is None:
            raise BagWriteError(f'topic {topic} was not added to {self.path}')
        with _refused_write(f'cannot write bag {self.path}'):
            writer.write(conn, int(timestamp_ns), data)
        self.counts[topic] += 1

    def close(self) -> None:
        """
        Write index and metadata.yaml; with overwrite, then replace the old bag.

        :raises BagWriteError: The disk refused the final writes (the bag is then incomplete).

        """
        writer, self._writer = self._writer, None
        if writer is None:
            return
        with _refused_write(f'cannot finish bag {self.path}', '; the bag is incomplete'):
            writer.close()
        if self._staging is not None:
            staged = self._staging / self.path.name
            old = self._staging / (self.path.name + '.old')
            try:
                os.replace(self.path, old)
                os.replace(staged, self.path)
            except OSError as err:
                if old.exists() and not self.path.exists():
                    os.replace(old, self.path)  # put the old bag back where it was
                self._staging = None  # keep both bags: nothing below may remove them
                raise BagWriteError(
                    f'cannot replace {self.path}: {err.strerror}; old bag kept, new bag left '
                    f'at {staged}') from None
            shutil.rmtree(self._staging, ignore_errors=True)
            self._staging = None

    def abort(self) -> None:
        """Give up without index or metadata (used after a write error)."""
        writer, self._writer = self._writer, None
        if writer is not None:
            try:
                writer.abort()
            except Exception:  # noqa: B902 - aborting must not raise over the first error
                pass
        if self._staging is not None:
            shutil.rmtree(self._staging, ignore_errors=True)
            self._staging = None

    def _require_open(self) -> Writer:
        if self._writer is None:
            raise BagWriteError(f'bag {self.path} is not open for writing')
        return self._writer

    def __enter__(self) -> BagWriter:
        """Open on entering the context."""
        self.open()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 traceback: TracebackType | None) -> None:
        """Close on a clean exit, abort on an exception."""
        if exc_type is None:
            self.close()
        else:
            self.abort()
