"""
Trial bags: write rosbag2 bags (mcap or sqlite3) without a ROS install.

Reading them is :mod:`gantry_experiments.bags.read`.

Bags are written and read with the pure-Python ``rosbags`` library and the ROS 2 Jazzy
typestore, extended with the graph's own messages (``gantry_interfaces``) read from the .msg
text of their install (:func:`interface_share`); this module imports only ``rosbags`` and the
standard library, never rclpy.

What a bag holds, so that ``ros2 bag info``/``play`` on Jazzy, Foxglove and PlotJuggler can
read it:

- ``metadata.yaml`` in rosbag2 format version 9 (the version Jazzy's rosbag2 0.26 writes),
  with the storage identifier (``mcap`` or ``sqlite3``), the message counts, per topic the
  type, ``cdr`` serialization, the RIHS01 type hash and the offered QoS profile, and the
  bag's conventions in ``custom_data`` (:meth:`TrialBagWriter.note`);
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

import functools
import importlib.util
import os
import struct
from contextlib import suppress
from pathlib import Path
from types import TracebackType
from typing import Any, Final

from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.serde import SerdeError
from rosbags.typesys import get_typestore, get_types_from_msg, Stores
from rosbags.typesys.store import Typestore

#: rosbag2 metadata format version written; rosbag2 0.26 (Jazzy) writes and reads version 9.
BAG_VERSION: Final = 9
#: Storage identifiers, as in ``metadata.yaml`` and ``ros2 bag record -s``.
STORAGES = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
BAG_STORAGES = (*STORAGES, 'none')
"""What a run may ask for: a storage, or no bags."""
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



def offered_qos(profile: Any) -> Qos:
    """
    Return the offered QoS of a publisher's profile, as the bag records it.

    ``profile`` is an ``rclpy.qos.QoSProfile`` (read by attribute, so rclpy is not imported):
    its history, depth, reliability and durability; rmw's enum values are rosbags' too.
    """
    return Qos(QosHistory(int(profile.history)), int(profile.depth),
               QosReliability(int(profile.reliability)), QosDurability(int(profile.durability)),
               _INFINITE, _INFINITE, QosLiveliness.AUTOMATIC, _INFINITE, False)


#: A CSV table: the header and the rows.
_CDR_HEADERS = (b'\x00\x00', b'\x00\x01')  # CDR big-endian, CDR little-endian
_INT64_MAX = 2**63 - 1


class BagError(RuntimeError):
    """A bag cannot be written or read (it exists, is missing, has no such topic, ...)."""


class IncompleteBagError(BagError):
    """The bag was not closed successfully: only its ``.partial`` folder exists."""


#: The package of the graph's own message types, registered in :func:`typestore`.
INTERFACE_PACKAGE: Final = 'gantry_interfaces'


def interface_prefixes() -> list[Path]:
    """
    Return the install prefixes searched for ``share/gantry_interfaces``, in order.

    The entries of AMENT_PREFIX_PATH (a sourced setup script, the Docker image), then the
    prefix of the importable gantry_interfaces package: the venv of ``make build`` sets no
    AMENT_PREFIX_PATH but imports the colcon install. The package is located, not imported
    (its import would load the typesupport libraries).
    """
    prefixes = [Path(p) for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)
                if p]
    spec = importlib.util.find_spec(INTERFACE_PACKAGE)
    if spec is not None and spec.origin:
        # <prefix>/lib/pythonX.Y/site-packages/gantry_interfaces/__init__.py -> <prefix>
        origin = Path(spec.origin).resolve()
        if len(origin.parents) > 4:
            prefixes.append(origin.parents[4])
    return prefixes


def interface_share() -> Path:
    """Return the first ``<prefix>/share/gantry_interfaces`` with .msg files; BagError if none."""
    prefixes = interface_prefixes()
    for prefix in prefixes:
        share = prefix / 'share' / INTERFACE_PACKAGE
        if any(share.glob('msg/*.msg')):
            return share
    searched = ', '.join(str(p) for p in prefixes) or 'none'
    raise BagError(
        f'the message definitions of {INTERFACE_PACKAGE} were not found: no '
        f'share/{INTERFACE_PACKAGE}/msg/*.msg under AMENT_PREFIX_PATH nor next to an '
        f'importable {INTERFACE_PACKAGE} (prefixes searched: {searched}); run make build, '
        'or source the install\'s setup script')


@functools.lru_cache(maxsize=None)
def typestore() -> Typestore:
    """
    Return the ROS 2 Jazzy typestore of rosbags with the gantry_interfaces messages (built once).

    The types are registered from the installed .msg text, so their definitions and RIHS01
    hashes are those rosidl generated; raise BagError if the install is not found.
    """
    store = get_typestore(Stores.ROS2_JAZZY)
    types: dict[str, Any] = {}
    for path in sorted(interface_share().glob('msg/*.msg')):
        types.update(get_types_from_msg(path.read_text(encoding='utf-8'),
                                        f'{INTERFACE_PACKAGE}/msg/{path.stem}'))
    store.register(types)
    return store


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

    def note(self, key: str, value: str) -> None:
        """Record ``key: value`` in metadata.yaml's ``custom_data`` (a convention of the bag)."""
        self._open_writer().set_custom_data(key, value)

    def add_topic(self, topic: str, msgtype: str, qos: Any = 'reliable') -> None:
        """
        Declare a topic, its message type (like 'sensor_msgs/msg/JointState') and its QoS.

        The connection records the type's full message definition and RIHS01 hash from
        :func:`typestore`. ``qos`` is the publisher's ``rclpy.qos.QoSProfile`` (the graph's
        bags), or 'reliable' (keep last 10, reliable, volatile) or 'transient_local' (keep last
        1, reliable, transient local); it is recorded as the topic's offered QoS profile, which
        ``ros2 bag play`` offers again.
        """
        writer = self._open_writer()
        if not isinstance(qos, str):
            offered = offered_qos(qos)
        elif qos not in QOS_PROFILES:
            raise ValueError(f'{topic}: qos {qos!r} is not supported; choose one of '
                             f'{sorted(QOS_PROFILES)}')
        else:
            offered = QOS_PROFILES[qos]
        if not topic.startswith('/'):
            raise ValueError(f'topic {topic!r} must be an absolute name (start with "/")')
        if topic in self._connections:
            raise ValueError(f'{topic}: added already')
        store = typestore()
        if msgtype not in store.fielddefs or '/msg/' not in msgtype:
            raise ValueError(f'{topic}: {msgtype!r} is not a ROS 2 Jazzy message type known '
                             f'to rosbags, nor one of {INTERFACE_PACKAGE} (expected a name '
                             "like 'sensor_msgs/msg/JointState')")
        msgdef, _ = store.generate_msgdef(msgtype, ros_version=2)
        self._connections[topic] = writer.add_connection(
            topic, msgtype, msgdef=msgdef, rihs01=store.hash_rihs01(msgtype),
            serialization_format='cdr', offered_qos_profiles=[offered])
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
