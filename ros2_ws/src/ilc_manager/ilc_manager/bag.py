"""
Trial bags: write and read rosbag2 bags (mcap or sqlite3) without a ROS install.

Bags are written and read with the pure-Python ``rosbags`` library and the ROS 2 Jazzy
typestore; this module imports only ``rosbags`` and the standard library, never rclpy.

What a bag holds, so that ``ros2 bag info``/``play`` on Jazzy, Foxglove and PlotJuggler can
read it:

- ``metadata.yaml`` in rosbag2 format version 9 (the version Jazzy's rosbag2 0.26 writes),
  with the storage identifier (``mcap`` or ``sqlite3``), the message counts, and per topic the
  type, ``cdr`` serialization, the RIHS01 type hash and the offered QoS profile;
- the storage file, with the full message definition of every type (the ``ros2msg`` text of the
  type and all the types it uses) as the mcap schema or in the sqlite3
  ``message_definitions`` table.

**Incomplete bags are marked by their name.** ``TrialBagWriter(path)`` writes the bag into
``<path>.partial/<name>/`` and, only once the bag is closed successfully (storage finished,
``metadata.yaml`` written, both flushed to disk), renames it to ``<path>`` and removes the then
empty ``<path>.partial/``. A crash or an exception before that leaves ``<path>.partial/``
behind and no ``<path>``; the reading functions refuse it with :class:`IncompleteBagError`.
Earlier bags are never opened for writing, so a crash cannot damage them, and an existing
``<path>`` (or ``<path>.partial``) is refused, never overwritten.

**Messages are stored in canonical CDR.** ``rclpy.serialization.serialize_message`` (with
rmw_fastrtps) returns a buffer sized by an upper-bound estimate: depending on the content it
ends with several bytes that are not part of the message, and its alignment padding is not
zeroed. rosbags (and other strict CDR readers) reject such a buffer. :meth:`TrialBagWriter.write`
therefore parses each message against its topic's type (which also checks that it is one) and
stores the exact little-endian CDR encoding of the same values: every field is kept bit for
bit, the padding is zero and the length is exact, so the same messages always give the same
bytes.
"""

from __future__ import annotations

import csv
import functools
import io
import os
import re
import struct
from contextlib import contextmanager, suppress
from pathlib import Path
from types import TracebackType
from typing import Any, Callable, Final, Iterator, Sequence, TextIO

from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import Reader, ReaderError, StoragePlugin, Writer, WriterError
from rosbags.serde import SerdeError
from rosbags.typesys import get_typestore, Stores
from rosbags.typesys.store import Typestore

#: rosbag2 metadata format version written; rosbag2 0.26 (Jazzy) writes and reads version 9.
BAG_VERSION: Final = 9
#: Storage identifiers, as in ``metadata.yaml`` and ``ros2 bag record -s``.
STORAGES = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
#: Suffix of the folder a bag is written in until it is closed successfully.
PARTIAL_SUFFIX = '.partial'
METADATA_FILE = 'metadata.yaml'

# What rmw reports for a default (infinite) deadline, lifespan and lease duration.
_INFINITE = QosTime(9223372036, 854775807)
#: The offered QoS profile recorded for each ``qos`` option of :meth:`TrialBagWriter.add_topic`.
QOS_PROFILES = {
    'reliable': Qos(QosHistory.KEEP_LAST, 10, QosReliability.RELIABLE, QosDurability.VOLATILE,
                    _INFINITE, _INFINITE, QosLiveliness.AUTOMATIC, _INFINITE, False),
    'transient_local': Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE,
                           QosDurability.TRANSIENT_LOCAL, _INFINITE, _INFINITE,
                           QosLiveliness.AUTOMATIC, _INFINITE, False),
}

#: A CSV table: the header and the rows.
Table = tuple[list[str], list[list[str]]]
_CDR_HEADERS = (b'\x00\x00', b'\x00\x01')  # CDR big-endian, CDR little-endian
_INT64_MAX = 2**63 - 1


class BagError(RuntimeError):
    """A bag cannot be written or read (it exists, is missing, has no such topic, ...)."""


class IncompleteBagError(BagError):
    """The bag was not closed successfully: only its ``.partial`` folder exists."""


@functools.lru_cache(maxsize=None)
def typestore() -> Typestore:
    """Return the ROS 2 Jazzy typestore of rosbags (built once)."""
    return get_typestore(Stores.ROS2_JAZZY)


def partial_path(path: Path | str) -> Path:
    """Return the folder a bag at ``path`` is written in until it is closed."""
    path = Path(path)
    return path.with_name(path.name + PARTIAL_SUFFIX)


def _fsync_tree(folder: Path) -> None:
    """Flush the files of ``folder`` and the folder itself to disk."""
    for entry in folder.iterdir():
        if entry.is_file():
            with open(entry, 'rb') as handle:
                os.fsync(handle.fileno())
    _fsync_dir(folder)


def _fsync_dir(folder: Path) -> None:
    """Flush a folder's entries to disk, where the platform allows it."""
    with suppress(OSError):
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


class TrialBagWriter:
    """
    Write one rosbag2 bag of already CDR-serialized messages; use as a context manager.

    Example::

        with TrialBagWriter(Path('bags/trial_0001'), storage='mcap') as bag:
            bag.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
            bag.write('/joint_states', stamp_ns, serialize_message(msg))

    The bag is written in ``<path>.partial/`` and renamed to ``<path>`` when the ``with`` block
    ends without an exception (see the module docstring); after an exception the ``.partial``
    folder is left as it is, and the exception propagates.
    """

    def __init__(self, path: Path | str, storage: str = 'mcap') -> None:
        """Check the options; ``path`` and ``<path>.partial`` must not exist."""
        if storage not in STORAGES:
            raise ValueError(
                f'storage {storage!r} is not supported; choose one of {sorted(STORAGES)}')
        self.path = Path(path)
        if not self.path.name or self.path.name in ('.', '..'):
            raise ValueError(f'{path!s}: not a usable bag name')
        if self.path.name.endswith(PARTIAL_SUFFIX):
            raise ValueError(f'{path!s}: a bag name must not end with {PARTIAL_SUFFIX!r}, '
                             'which marks incomplete bags')
        self.storage = storage
        self.partial = partial_path(self.path)
        self._check_free()
        self._writer: Writer | None = None
        self._connections: dict[str, Any] = {}
        self._counts: dict[str, int] = {}
        self._closed = False

    def _check_free(self) -> None:
        """Refuse a bag path, or its ``.partial`` folder, that exists already."""
        if self.path.exists() or self.path.is_symlink():
            raise BagError(f'{self.path}: exists already; a bag is never overwritten, '
                           'choose a new name')
        if self.partial.exists() or self.partial.is_symlink():
            raise BagError(f'{self.partial}: an incomplete bag of an interrupted run is in '
                           'the way; inspect or remove it, or choose a new name')

    @property
    def message_counts(self) -> dict[str, int]:
        """Return the number of messages written so far, per topic."""
        return dict(self._counts)

    def open(self) -> None:
        """Create ``<path>.partial/`` and open the storage in it (``__enter__`` does this)."""
        if self._writer is not None or self._closed:
            raise BagError(f'{self.path}: the writer was opened already')
        self._check_free()
        try:
            self.partial.mkdir(parents=True)
        except FileExistsError:
            raise BagError(f'{self.partial}: created by someone else meanwhile') from None
        writer = Writer(self.partial / self.path.name, version=BAG_VERSION,
                        storage_plugin=STORAGES[self.storage])
        try:
            writer.open()
        except (WriterError, OSError) as exc:
            with suppress(OSError):
                self.partial.rmdir()
            raise BagError(f'{self.partial}: cannot open the storage: {exc}') from exc
        self._writer = writer

    def _open_writer(self) -> Writer:
        """Return the open rosbags writer, or raise if the bag is not open."""
        if self._writer is None:
            state = 'closed' if self._closed else 'not open (use it in a with block)'
            raise BagError(f'{self.path}: the writer is {state}')
        return self._writer

    def add_topic(self, topic: str, msgtype: str, qos: str = 'reliable') -> None:
        """
        Declare a topic, its message type (like 'sensor_msgs/msg/JointState') and its QoS.

        The connection records the type's full message definition and RIHS01 hash from the
        ROS 2 Jazzy typestore. ``qos`` is 'reliable' (keep last 10, reliable, volatile) or
        'transient_local' (keep last 1, reliable, transient local), recorded as the topic's
        offered QoS profile, which ``ros2 bag play`` offers again.
        """
        writer = self._open_writer()
        if qos not in QOS_PROFILES:
            raise ValueError(f'{topic}: qos {qos!r} is not supported; choose one of '
                             f'{sorted(QOS_PROFILES)}')
        if not topic.startswith('/'):
            raise ValueError(f'topic {topic!r} must be an absolute name (start with "/")')
        if topic in self._connections:
            raise ValueError(f'{topic}: added already')
        store = typestore()
        if msgtype not in store.fielddefs or '/msg/' not in msgtype:
            raise ValueError(f'{topic}: {msgtype!r} is not a ROS 2 Jazzy message type known '
                             "to rosbags (expected a name like 'sensor_msgs/msg/JointState')")
        msgdef, _ = store.generate_msgdef(msgtype, ros_version=2)
        self._connections[topic] = writer.add_connection(
            topic, msgtype, msgdef=msgdef, rihs01=store.hash_rihs01(msgtype),
            serialization_format='cdr', offered_qos_profiles=[QOS_PROFILES[qos]])
        self._counts[topic] = 0

    def write(self, topic: str, stamp_ns: int, cdr: bytes | bytearray | memoryview,
              canonical: bool = False) -> None:
        """
        Write one CDR-serialized message (with its 4-byte encapsulation header) at stamp_ns.

        ``cdr`` is what ``rclpy.serialization.serialize_message`` returns; it is checked
        against the topic's type and stored in canonical form (see the module docstring).
        ``canonical=True`` stores bytes that are already exact, such as those of
        :mod:`gantry_common.cdr` (zero padding, exact length), as they are: the re-encoding
        costs about 0.1 ms a message. ``stamp_ns`` is the bag (receive) time in
        nanoseconds, 0 <= stamp_ns < 2**63.
        """
        writer = self._open_writer()
        connection = self._connections.get(topic)
        if connection is None:
            raise ValueError(f'{topic}: not added; call add_topic first (topics: '
                             f'{", ".join(self._connections) or "none"})')
        if isinstance(stamp_ns, bool) or not isinstance(stamp_ns, int):
            raise ValueError(f'{topic}: stamp_ns must be an int, not {type(stamp_ns).__name__}')
        if not 0 <= stamp_ns <= _INT64_MAX:
            raise ValueError(f'{topic}: stamp_ns {stamp_ns} is outside [0, 2**63)')
        data = bytes(cdr) if canonical else canonical_cdr(connection.msgtype, cdr)
        writer.write(connection, stamp_ns, data)
        self._counts[topic] += 1

    def close(self) -> Path:
        """
        Finish the bag, flush it to disk and rename it to its final path; return that path.

        On failure the bag stays in ``<path>.partial/`` and the error propagates.
        """
        if self._closed:
            return self.path
        writer = self._open_writer()
        inner = self.partial / self.path.name
        try:
            writer.close()
        except BaseException:
            self.abort()
            raise
        self._writer = None
        self._closed = True
        if self.path.exists() or self.path.is_symlink():
            raise BagError(f'{self.path}: appeared while the bag was written; the bag is left '
                           f'in {inner}')
        try:
            _fsync_tree(inner)
            os.rename(inner, self.path)
        except OSError as exc:
            raise BagError(f'{self.path}: cannot move the finished bag from {inner}: '
                           f'{exc}') from exc
        with suppress(OSError):
            self.partial.rmdir()
        _fsync_dir(self.path.parent)
        return self.path

    def abort(self) -> None:
        """Stop writing and leave the incomplete bag in ``<path>.partial/``."""
        writer, self._writer = self._writer, None
        self._closed = True
        if writer is not None:
            with suppress(Exception):
                writer.abort()

    def __enter__(self) -> TrialBagWriter:
        """Open the bag."""
        self.open()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 traceback: TracebackType | None) -> None:
        """Close the bag, or after an exception leave it incomplete in ``.partial``."""
        if exc_type is None:
            self.close()
        else:
            self.abort()


def canonical_cdr(msgtype: str, cdr: bytes | bytearray | memoryview) -> bytes:
    """
    Return the exact little-endian CDR encoding of a serialized message of ``msgtype``.

    Bytes past the end of the message are dropped and the alignment padding is zeroed; every
    field keeps its value bit for bit. Raise ValueError if ``cdr`` is not a ``msgtype``.
    """
    raw = memoryview(cdr).cast('B')
    if len(raw) < 4 or bytes(raw[:2]) not in _CDR_HEADERS:
        raise ValueError(f'{msgtype}: not CDR data (it must start with the 4-byte '
                         'encapsulation header 00 01 00 00 that serialize_message writes)')
    store = typestore()
    msgdef = store.get_msgdef(msgtype)
    deserialize = msgdef.deserialize_cdr_le if raw[1] else msgdef.deserialize_cdr_be
    try:
        message, _ = deserialize(raw[4:], 0, msgdef.cls, store)
        return bytes(store.serialize_cdr(message, msgtype, little_endian=True))
    except (struct.error, UnicodeDecodeError, ValueError, IndexError, SerdeError) as exc:
        raise ValueError(f'the data is not a serialized {msgtype}: {exc}') from exc


def _check_bag(path: Path) -> None:
    """Raise a clear BagError unless ``path`` is a complete rosbag2 bag folder."""
    partial = partial_path(path)
    if path.name.endswith(PARTIAL_SUFFIX) or path.parent.name.endswith(PARTIAL_SUFFIX):
        raise IncompleteBagError(
            f'{path}: incomplete bag (its writer did not finish: crashed or interrupted); '
            'its data may be truncated, so it is not read')
    if not path.exists():
        if partial.exists():
            raise IncompleteBagError(
                f'{path}: no such bag, only the incomplete {partial} (its writer did not '
                'finish: crashed or interrupted)')
        raise BagError(f'{path}: no such bag')
    if not path.is_dir():
        raise BagError(f'{path}: not a bag folder (a rosbag2 bag is a folder with '
                       f'{METADATA_FILE})')
    if not (path / METADATA_FILE).is_file():
        raise BagError(f'{path}: not a complete rosbag2 bag (no {METADATA_FILE})')


@contextmanager
def _open_reader(path: Path | str) -> Iterator[Reader]:
    """Open a complete bag with rosbags; turn its errors into BagError."""
    path = Path(path)
    _check_bag(path)
    try:
        with Reader(path) as reader:
            yield reader
    except (ReaderError, FileNotFoundError) as exc:
        raise BagError(f'{path}: cannot read the bag: {exc}') from exc


def _metadata_scalar(path: Path, key: str) -> str | None:
    """
    Return a scalar of ``rosbag2_bagfile_information`` in ``metadata.yaml``.

    rosbags and rosbag2 (yaml-cpp) both write these keys indented by two spaces, so a regular
    expression reads them without a YAML library.
    """
    text = (path / METADATA_FILE).read_text(encoding='utf-8')
    match = re.search(rf'^  {key}: *[\'"]?([\w.-]+)', text, re.MULTILINE)
    return match.group(1) if match else None


def bag_info(path: Path | str) -> dict[str, Any]:
    """
    Return a summary of a complete bag.

    Keys: ``path``, ``storage_id`` ('mcap' or 'sqlite3'), ``version`` (rosbag2 metadata
    version), ``message_count``, ``start_ns`` and ``end_ns`` (first and last bag time stamps,
    None if empty), ``duration_ns`` (end - start) and ``topics``: ``{topic: {'type': msgtype,
    'count': messages}}`` in the order of the metadata.
    """
    path = Path(path)
    with _open_reader(path) as reader:
        topics: dict[str, dict[str, Any]] = {}
        for connection in reader.connections:
            entry = topics.setdefault(connection.topic, {'type': connection.msgtype,
                                                         'count': 0})
            if entry['type'] != connection.msgtype:
                entry['type'] += ', ' + connection.msgtype
            entry['count'] += connection.msgcount
        count = reader.message_count
        # rosbags reports an exclusive end (last stamp + 1) and duration (+ 1).
        start = reader.start_time if count else None
        end = reader.end_time - 1 if count else None
    version = _metadata_scalar(path, 'version')
    return {
        'path': str(path),
        'storage_id': _metadata_scalar(path, 'storage_identifier'),
        'version': int(version) if version is not None else None,
        'message_count': count,
        'start_ns': start,
        'end_ns': end,
        'duration_ns': end - start if start is not None and end is not None else 0,
        'topics': topics,
    }


def _read(path: Path | str, topic: str) -> tuple[str, list[tuple[int, Any]]]:
    """Return the type of ``topic`` and its (bag time ns, message) pairs in time order."""
    store = typestore()
    with _open_reader(path) as reader:
        connections = [c for c in reader.connections if c.topic == topic]
        if not connections:
            names = sorted({c.topic for c in reader.connections})
            raise BagError(f'{path}: no topic {topic!r}; the bag has: '
                           f'{", ".join(names) or "no topics"}')
        types = {c.msgtype for c in connections}
        if len(types) > 1:
            raise BagError(f'{path}: topic {topic} has several types: {sorted(types)}')
        msgtype = types.pop()
        if msgtype not in store.fielddefs:
            raise BagError(f'{path}: {topic} has type {msgtype}, which is not in the ROS 2 '
                           'Jazzy typestore')
        try:
            messages = [(stamp, store.deserialize_cdr(raw, msgtype))
                        for _, stamp, raw in reader.messages(connections=connections)]
        except SerdeError as exc:
            raise BagError(f'{path}: {topic}: cannot decode a message: {exc}') from exc
    return msgtype, messages


def read_topic(path: Path | str, topic: str) -> list[tuple[int, object]]:
    """
    Return the messages of ``topic`` as (bag time stamp in ns, message) pairs in time order.

    The messages are rosbags message objects (dataclasses with the ROS field names; arrays
    of numbers are numpy arrays), decoded with the Jazzy typestore: no ROS install is needed.
    """
    return _read(path, topic)[1]


def _stamp_ns(time: Any) -> int:
    """Return a builtin_interfaces/Time as integer nanoseconds."""
    return int(time.sec) * 1_000_000_000 + int(time.nanosec)


def _float(value: Any) -> str:
    """Return a float cell: repr, which round-trips exactly."""
    return repr(float(value))


def _joint_state_table(messages: Sequence[tuple[int, Any]]) -> Table:
    """Flatten JointState: stamp_ns (header.stamp), then position/velocity/effort per joint."""
    names: dict[str, None] = {}
    for _, msg in messages:
        if len(set(msg.name)) != len(msg.name):
            raise BagError(f'JointState at {_stamp_ns(msg.header.stamp)} ns has a repeated '
                           f'joint name: {list(msg.name)}')
        names.update(dict.fromkeys(msg.name))
    fields = ('position', 'velocity', 'effort')
    header = ['stamp_ns'] + [f'{name}.{field}' for name in names for field in fields]
    rows = []
    for _, msg in messages:
        stamp = _stamp_ns(msg.header.stamp)
        cells: dict[str, str] = {}
        for field in fields:
            values = getattr(msg, field)
            if len(values) == 0:
                continue  # 'empty if not available'
            if len(values) != len(msg.name):
                raise BagError(f'JointState at {stamp} ns: {len(values)} {field} values for '
                               f'{len(msg.name)} names')
            for name, value in zip(msg.name, values):
                cells[f'{name}.{field}'] = _float(value)
        rows.append([str(stamp)] + [cells.get(column, '') for column in header[1:]])
    return header, rows


def _clock_table(messages: Sequence[tuple[int, Any]]) -> Table:
    """Flatten Clock: stamp_ns is the clock value."""
    return ['stamp_ns'], [[str(_stamp_ns(msg.clock))] for _, msg in messages]


def _string_table(messages: Sequence[tuple[int, Any]]) -> Table:
    """Flatten String: stamp_ns (bag time), data."""
    return ['stamp_ns', 'data'], [[str(stamp), msg.data] for stamp, msg in messages]


def _diagnostic_status_table(messages: Sequence[tuple[int, Any]]) -> Table:
    """Flatten DiagnosticStatus: stamp_ns (bag time), level, name, message, one column a key."""
    fixed = ['stamp_ns', 'level', 'name', 'message']
    keys: dict[str, None] = {}
    for stamp, msg in messages:
        own = [kv.key for kv in msg.values]
        if len(set(own)) != len(own):
            raise BagError(f'DiagnosticStatus at {stamp} ns has a repeated key: {own}')
        clash = set(own) & set(fixed)
        if clash:
            raise BagError(f'DiagnosticStatus at {stamp} ns: key {sorted(clash)} clashes with '
                           f'the columns {fixed}')
        keys.update(dict.fromkeys(own))
    rows = []
    for stamp, msg in messages:
        values = {kv.key: kv.value for kv in msg.values}
        rows.append([str(stamp), str(int(msg.level)), msg.name, msg.message]
                    + [values.get(key, '') for key in keys])
    return fixed + list(keys), rows


#: The message types ``export_csv`` can flatten, and how.
EXPORTERS: dict[str, Callable[[Sequence[tuple[int, Any]]], Table]] = {
    'sensor_msgs/msg/JointState': _joint_state_table,
    'rosgraph_msgs/msg/Clock': _clock_table,
    'std_msgs/msg/String': _string_table,
    'diagnostic_msgs/msg/DiagnosticStatus': _diagnostic_status_table,
}


def export_csv(path: Path | str, topic: str, out_file: Path | str | TextIO) -> int:
    """
    Write the messages of one topic as CSV; return the number of rows.

    Columns: ``sensor_msgs/msg/JointState``: stamp_ns (header.stamp), then
    ``<name>.position``, ``<name>.velocity``, ``<name>.effort`` per joint name (in order of
    first appearance; a cell is empty where a message has no such value);
    ``rosgraph_msgs/msg/Clock``: stamp_ns (the clock value); ``std_msgs/msg/String``:
    stamp_ns (bag time), data; ``diagnostic_msgs/msg/DiagnosticStatus``: stamp_ns (bag time),
    level, name, message and one column per key of ``values``. Floats are written with repr
    (exact). ``out_file`` is a text stream, or a file path that must not exist (the file
    appears complete or not at all).
    """
    msgtype, messages = _read(path, topic)
    exporter = EXPORTERS.get(msgtype)
    if exporter is None:
        raise BagError(f'{topic}: cannot export type {msgtype} to CSV; supported types: '
                       f'{", ".join(EXPORTERS)}')
    header, rows = exporter(messages)
    if isinstance(out_file, (str, Path)):
        buffer = io.StringIO()
        _write_rows(buffer, header, rows)
        _write_new_file(Path(out_file), buffer.getvalue())
    else:
        _write_rows(out_file, header, rows)
    return len(rows)


def _write_rows(handle: TextIO, header: list[str], rows: list[list[str]]) -> None:
    """Write a header and rows as CSV."""
    writer = csv.writer(handle, lineterminator='\n')
    writer.writerow(header)
    writer.writerows(rows)


def _write_new_file(path: Path, text: str) -> None:
    """Write a new file atomically; refuse to overwrite an existing one."""
    if path.exists() or path.is_symlink():
        raise BagError(f'{path}: exists already; it is not overwritten')
    temporary = path.with_name(f'.{path.name}.{os.getpid()}.tmp')
    try:
        with open(temporary, 'x', encoding='utf-8', newline='') as handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())
        try:
            os.link(temporary, path)  # fails, unlike rename, if path appeared meanwhile
        except FileExistsError:
            raise BagError(f'{path}: exists already; it is not overwritten') from None
    except OSError as exc:
        raise BagError(f'{path}: cannot write: {exc}') from exc
    finally:
        with suppress(FileNotFoundError):
            temporary.unlink()
