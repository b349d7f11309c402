"""
Read the trial bags of :mod:`ilc_manager.bag_writer`: info, one topic, or CSV, with no ROS.

Messages are decoded with the writer's typestore: the ROS 2 Jazzy types and the graph's own
``gantry_interfaces`` messages. A bag whose writer did not finish is marked by its
``.partial`` name and refused with :class:`~ilc_manager.bag_writer.IncompleteBagError`.
"""

from __future__ import annotations

import csv
import io
import os
import re
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence, TextIO

import numpy as np
from rosbags.rosbag2 import Reader, ReaderError
from rosbags.serde import SerdeError

from gantry_common.interface import AXES, DIAGNOSTIC_FIELDS
from ilc_manager.bag_writer import (METADATA_FILE, PARTIAL_SUFFIX, BagError, IncompleteBagError,
                                    partial_path, typestore)

Table = tuple[list[str], list[list[str]]]
"""A CSV table: the header and the rows, as text."""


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
        inside = bags_in(path)
        if inside:
            raise BagError(f'{path}: a folder of {len(inside)} bags, not a bag; name one: '
                           f'{path / inside[0].name}' + (f' ... {inside[-1].name}'
                                                         if len(inside) > 1 else ''))
        raise BagError(f'{path}: not a complete rosbag2 bag (no {METADATA_FILE})')


def bags_in(folder: Path | str) -> list[Path]:
    """Return the complete bags directly inside ``folder`` (a run's ``bags/``), by name."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    return sorted(child for child in folder.iterdir()
                  if child.is_dir() and (child / METADATA_FILE).is_file()
                  and not child.name.endswith(PARTIAL_SUFFIX))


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
            raise BagError(f'{path}: {topic} has type {msgtype}, which is neither a ROS 2 '
                           'Jazzy type nor one of gantry_interfaces')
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
    of numbers are numpy arrays), decoded with the Jazzy typestore and the gantry_interfaces
    .msg files of the install: no ROS install is needed.
    """
    return _read(path, topic)[1]


def _stamp_ns(time: Any) -> int:
    """Return a builtin_interfaces/Time as integer nanoseconds."""
    return int(time.sec) * 1_000_000_000 + int(time.nanosec)


def _float(value: Any) -> str:
    """Return a float cell: repr, which round-trips exactly."""
    return repr(float(value))


def _joint_state_table(messages: Sequence[tuple[int, Any]]) -> Table:
    """
    Flatten JointState: stamp_ns (header.stamp), then position/velocity/effort per joint.

    Messages of one stamp that name different joints are one row (``/gantry/command``: a
    message per axis and sample, so a row per sample with a column per axis); a field that
    no message holds has no column.
    """
    names: dict[str, None] = {}
    for _, msg in messages:
        if len(set(msg.name)) != len(msg.name):
            raise BagError(f'JointState at {_stamp_ns(msg.header.stamp)} ns has a repeated '
                           f'joint name: {list(msg.name)}')
        names.update(dict.fromkeys(msg.name))
    fields = ('position', 'velocity', 'effort')
    rows: list[tuple[int, dict[str, str], set[str]]] = []  # stamp, cells, joints named
    latest: dict[int, tuple[int, dict[str, str], set[str]]] = {}  # the last row of a stamp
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
        row = latest.get(stamp)
        if row is None or row[2] & set(msg.name) or not msg.name:  # a joint again: a new row
            row = (stamp, {}, set())
            latest[stamp] = row
            rows.append(row)
        row[1].update(cells)
        row[2].update(msg.name)
    held = {column for _, cells, _ in rows for column in cells}
    header = ['stamp_ns'] + [f'{name}.{field}' for name in names for field in fields
                             if f'{name}.{field}' in held]
    return header, [[str(stamp)] + [cells.get(column, '') for column in header[1:]]
                    for stamp, cells, _ in rows]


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


def _axis_diagnostics_table(messages: Sequence[tuple[int, Any]]) -> Table:
    """Flatten gantry AxisDiagnostics: stamp_ns (header.stamp), axis, s ... u."""
    return (['stamp_ns', 'axis', *DIAGNOSTIC_FIELDS],
            [[str(_stamp_ns(msg.header.stamp)), msg.axis,
              *(_float(getattr(msg, name)) for name in DIAGNOSTIC_FIELDS)]
             for _, msg in messages])


TRIAL_STATUS_TYPE = 'gantry_interfaces/msg/TrialStatus'
_WALL_FIGURES = ('longest_miss_run', 'latency_p50', 'latency_p99', 'latency_max',
                 'period_mean', 'period_std', 'period_worst', 'collections', 'samples',
                 'latency_bin_width')
"""The scalars of a WallClockStats after its mode and overruns, in message order (its
latency histogram is one column, the counts joined by spaces)."""


def _state_names() -> dict[int, str]:
    """Return TrialStatus' state constants by value, as lower-case names ('idle', ...)."""
    constants, _ = typestore().fielddefs[TRIAL_STATUS_TYPE]
    return {int(value): name.lower() for name, _, value in constants}


def _trial_status_table(messages: Sequence[tuple[int, Any]]) -> Table:
    """
    Flatten gantry TrialStatus: its scalars, one column per rejection reason, the wall figures.

    stamp_ns is header.stamp (when the state last changed); a reason a message does not list
    has the count 0; ``wall.overruns.<axis>`` are empty where the status has no overruns.
    """
    states = _state_names()
    reasons: dict[str, None] = {}
    for _, msg in messages:
        stamp = _stamp_ns(msg.header.stamp)
        own = [entry.reason for entry in msg.rejected]
        if len(set(own)) != len(own):
            raise BagError(f'TrialStatus at {stamp} ns counts a reason twice: {own}')
        if len(msg.wall.overruns) not in (0, len(AXES)):
            raise BagError(f'TrialStatus at {stamp} ns: {len(msg.wall.overruns)} overrun '
                           f'counts, expected one per axis ({len(AXES)})')
        reasons.update(dict.fromkeys(own))
    header = ['stamp_ns', 'state', 'trial', 'attempt', 'instance', 'samples_done', 'reason',
              'redelivered_commands', *(f'rejected.{reason}' for reason in reasons),
              'wall.mode', *(f'wall.overruns.{axis}' for axis in AXES),
              *(f'wall.{name}' for name in _WALL_FIGURES), 'wall.latency_histogram']
    rows = []
    for _, msg in messages:
        counts = {entry.reason: int(entry.count) for entry in msg.rejected}
        state = int(msg.state)
        overruns = [str(int(n)) for n in msg.wall.overruns] or [''] * len(AXES)
        wall = [str(int(value)) if isinstance(value, (int, np.integer)) else _float(value)
                for value in (getattr(msg.wall, name) for name in _WALL_FIGURES)]
        rows.append([str(_stamp_ns(msg.header.stamp)), states.get(state, str(state)),
                     str(int(msg.trial)), str(int(msg.attempt)), msg.instance,
                     str(int(msg.samples_done)), msg.reason, str(int(msg.redelivered_commands)),
                     *(str(counts.get(reason, 0)) for reason in reasons),
                     msg.wall.mode, *overruns, *wall,
                     ' '.join(str(int(n)) for n in msg.wall.latency_histogram)])
    return header, rows


#: The message types ``export_csv`` can flatten, and how.
EXPORTERS: dict[str, Callable[[Sequence[tuple[int, Any]]], Table]] = {
    'sensor_msgs/msg/JointState': _joint_state_table,
    'rosgraph_msgs/msg/Clock': _clock_table,
    'std_msgs/msg/String': _string_table,
    'diagnostic_msgs/msg/DiagnosticStatus': _diagnostic_status_table,
    'gantry_interfaces/msg/AxisDiagnostics': _axis_diagnostics_table,
    TRIAL_STATUS_TYPE: _trial_status_table,
}


def export_csv(path: Path | str, topic: str, out_file: Path | str | TextIO) -> int:
    """
    Write the messages of one topic as CSV; return the number of rows.

    Columns: ``sensor_msgs/msg/JointState``: stamp_ns (header.stamp), then
    ``<name>.position``, ``<name>.velocity``, ``<name>.effort`` per joint name (in order of
    first appearance; a cell is empty where a message has no such value, a field no message
    holds has no column; the messages of one stamp naming different joints are one row);
    ``rosgraph_msgs/msg/Clock``: stamp_ns (the clock value); ``std_msgs/msg/String``:
    stamp_ns (bag time), data; ``diagnostic_msgs/msg/DiagnosticStatus``: stamp_ns (bag time),
    level, name, message and one column per key of ``values``;
    ``gantry_interfaces/msg/AxisDiagnostics``: stamp_ns (header.stamp), axis, s, phi, rho, v,
    u_st, u_ilc, u; ``gantry_interfaces/msg/TrialStatus``: stamp_ns (header.stamp), state
    (its constant's name in lower case: idle, ready, running, done, aborted), trial,
    attempt, instance, samples_done, reason, redelivered_commands, ``rejected.<reason>`` per
    reason (in order of first appearance; 0 where a message does not list it), then
    ``wall.mode``, ``wall.overruns.<axis>`` and the other WallClockStats figures as
    ``wall.<name>`` (``wall.latency_histogram``: the counts, joined by spaces). Floats are
    written with repr (exact). ``out_file`` is a text stream, or a file path that must not
    exist (the file appears complete or not at all).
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
