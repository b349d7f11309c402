"""
The graph's ROS messages, in one place (the per-sample CDR layouts are in the ROS-free
:mod:`gantry_common.sample_messages`).

The typed messages of ``gantry_interfaces`` to and from the ROS-free records they carry:

- the trial status (:class:`gantry_common.status.TrialStatus`) of /gantry/trial_status and
  of the plant's status service;
- the whole-trial records (:class:`gantry_common.records.RecordTable`) as PlantRecord and
  ControllerRecord: typed per-sample arrays on the wire, the same table of
  :data:`~gantry_common.interface.PLANT_RECORD_FIELDS` or
  :data:`~gantry_common.interface.CONTROLLER_RECORD_FIELDS` in the cores, value for value;
- the announcement of the attempt about to run (:class:`gantry_common.attempt.AttemptId`),
  and how a node takes it (:func:`take_announcement`);
- the reference as one JointTrajectory.
"""

from __future__ import annotations

from array import array
from typing import Callable, Mapping, Sequence

import numpy as np
from builtin_interfaces.msg import Duration, Time
from gantry_interfaces.msg import (ControllerRecord, PlantAxisSeries, PlantRecord,
                                   RejectionCount, TrialAnnouncement, WallClockStats)
from gantry_interfaces.msg import TrialStatus as TrialStatusMsg
from std_msgs.msg import Header
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from gantry_common import interface as api
from gantry_common.attempt import AttemptId
from gantry_common.records import RecordError, RecordTable
from gantry_common.status import TrialStatus
from gantry_common.wall_figures import WallClockFigures, lockstep_figures

STATE_CODES = {api.STATE_IDLE: TrialStatusMsg.IDLE, api.STATE_READY: TrialStatusMsg.READY,
               api.STATE_RUNNING: TrialStatusMsg.RUNNING, api.STATE_DONE: TrialStatusMsg.DONE,
               api.STATE_ABORTED: TrialStatusMsg.ABORTED}
"""The trial states of :mod:`gantry_common.status` as TrialStatus.state codes."""
STATE_NAMES = {code: name for name, code in STATE_CODES.items()}

PLANT_SERIES = (('position', 'pos'), ('velocity', 'vel'), ('force', 'force'),
                ('command', 'u'))
"""PlantAxisSeries fields and the record columns they fill (``<column>_<axis>``)."""
CONTROLLER_SERIES = ('position', 'velocity', 'r', 'r_dot', *api.DIAGNOSTIC_FIELDS)
"""ControllerRecord arrays, named as the record columns they fill."""


def stamp(stamp_ns: int) -> Header:
    """Return a Header stamped ``stamp_ns`` (sim time), frame_id empty."""
    return Header(stamp=Time(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9))


def doubles(values: np.ndarray) -> array:
    """Return float64 values as the array type of a float64[] field (no per-value check)."""
    return array('d', np.ascontiguousarray(values, dtype=np.float64).tobytes())


WALL_SCALARS = ('longest_miss_run', 'latency_p50', 'latency_p99', 'latency_max',
                'period_mean', 'period_std', 'period_worst', 'collections', 'samples',
                'latency_bin_width')
"""The scalar fields that WallClockStats and WallClockFigures share, by name."""


def wall_to_message(figures: WallClockFigures) -> WallClockStats:
    """Return the timing figures of a trial as a WallClockStats."""
    return WallClockStats(mode=figures.mode, overruns=list(figures.overruns),
                          latency_histogram=list(figures.latency_histogram),
                          **{name: getattr(figures, name) for name in WALL_SCALARS})


def wall_from_message(msg: WallClockStats) -> WallClockFigures:
    """Read a WallClockStats."""
    return WallClockFigures(mode=msg.mode, overruns=tuple(int(n) for n in msg.overruns),
                            latency_histogram=tuple(int(n) for n in msg.latency_histogram),
                            **{name: getattr(msg, name) for name in WALL_SCALARS})


def status_to_message(status: TrialStatus, stamp_ns: int = 0,
                      wall: WallClockFigures | None = None) -> TrialStatusMsg:
    """
    Return the TrialStatus published on /gantry/trial_status, stamped ``stamp_ns``.

    ``wall`` is the attempt's timing so far (lock-step's zeros when None).
    """
    return TrialStatusMsg(
        header=stamp(stamp_ns), state=STATE_CODES[status.state], trial=status.trial,
        attempt=status.attempt, instance=status.instance, samples_done=status.samples_done,
        reason=status.reason, redelivered_commands=status.redelivered_commands,
        rejected=[RejectionCount(reason=r, count=n) for r, n in status.rejected.items()],
        wall=wall_to_message(wall or lockstep_figures(status.samples_done)))


def status_from_message(msg: TrialStatusMsg) -> TrialStatus:
    """Read a TrialStatus message; an unknown state code reads as 'unknown'."""
    return TrialStatus(state=STATE_NAMES.get(msg.state, 'unknown'), trial=msg.trial,
                       attempt=msg.attempt, samples_done=msg.samples_done,
                       instance=msg.instance,
                       rejected={r.reason: r.count for r in msg.rejected},
                       redelivered_commands=msg.redelivered_commands, reason=msg.reason)


def requested_attempt(request) -> AttemptId | None:
    """Return the attempt a Reset or StartTrial request names, or None if it names none."""
    try:
        return AttemptId(request.trial, request.attempt)
    except ValueError:
        return None


def fill_answer(response, result: tuple[bool, str], instance: str,
                attempt: AttemptId | None = None):
    """Fill a Reset or StartTrial answer: success, message, instance (and a Reset's attempt)."""
    response.success, response.message = result
    response.instance = instance
    if hasattr(response, 'attempt'):
        response.trial, response.attempt = (attempt.trial, attempt.attempt) if attempt \
            else (0, 0)
    return response


def announcement_message(attempt: AttemptId) -> TrialAnnouncement:
    """Return the announcement of /gantry/trial."""
    return TrialAnnouncement(trial=attempt.trial, attempt=attempt.attempt)


def announcement_from_message(msg: TrialAnnouncement) -> AttemptId:
    """Read an announcement; ValueError says why if it names no attempt."""
    try:
        return AttemptId(int(msg.trial), int(msg.attempt))
    except ValueError as exc:
        raise ValueError(f'{api.TRIAL}: {exc}') from None


def take_announcement(msg: TrialAnnouncement, announce: Callable[[AttemptId], None],
                      logger) -> None:
    """Hand the announced attempt to ``announce``; log and ignore what is not one."""
    try:
        announce(announcement_from_message(msg))
    except ValueError as exc:
        logger.error(f'announcement ignored: {exc}')


def _attempt_of(table: RecordTable, source: str) -> AttemptId:
    attempt = table.attempt_id
    if attempt is None:
        raise RecordError(f'{source}: the record names no attempt')
    return attempt


def plant_record_message(table: RecordTable, instance: str, sample_time: float,
                         stamp_ns: int, wall: WallClockFigures | None = None,
                         held: Mapping[str, Sequence[int]] | None = None) -> PlantRecord:
    """
    Return the plant's record table as a PlantRecord stamped ``stamp_ns`` (sim time).

    On the wall clock, ``wall`` holds the attempt's timing and ``held`` each axis's samples
    whose command was held; in lock-step both are None (zeros, nothing held).
    """
    attempt = _attempt_of(table, 'plant record')
    held = held or {}
    axes = [PlantAxisSeries(axis=axis, held=list(held.get(axis, ())),
                            **{field: doubles(table.column(f'{column}_{axis}'))
                               for field, column in PLANT_SERIES})
            for axis in api.AXES]
    return PlantRecord(header=stamp(stamp_ns), trial=attempt.trial, attempt=attempt.attempt,
                       instance=instance, sample_time=sample_time, axes=axes,
                       wall=wall_to_message(wall or lockstep_figures(table.data.shape[0])))


def _samples(values: Sequence[int], samples: int, what: str, source: str) -> tuple[int, ...]:
    """Return a list of samples, checked strictly increasing and within 0..samples-1."""
    out = tuple(int(k) for k in values)
    if any(b <= a for a, b in zip(out, out[1:])):
        raise RecordError(f'{source}: {what} samples are not increasing')
    if out and out[-1] >= samples:
        raise RecordError(f'{source}: {what} at sample {out[-1]}, beyond the {samples} '
                          'samples')
    return out


def held_from_message(msg: PlantRecord, source: str) -> dict[str, tuple[int, ...]]:
    """
    Return each axis's held samples of a PlantRecord (all empty in lock-step).

    RecordError names ``source`` if a list is not strictly increasing within the trial.
    """
    return {series.axis: _samples(series.held, len(series.command), f'{series.axis} held',
                                  source)
            for series in msg.axes}


def skipped_from_message(msg: ControllerRecord, source: str) -> tuple[int, ...]:
    """
    Return the samples a ControllerRecord's controller skipped (empty in lock-step).

    RecordError names ``source`` if the list is not strictly increasing within the trial.
    """
    return _samples(msg.skipped, len(msg.u), f'{msg.axis} skipped', source)


def controller_record_message(table: RecordTable, axis: str, instance: str, law: str,
                              sample_time: float, stamp_ns: int,
                              skipped: Sequence[int] = ()) -> ControllerRecord:
    """
    Return a controller's record table as a ControllerRecord stamped ``stamp_ns``.

    ``skipped`` names the samples it never acted on (wall clock; NaN rows of the table).
    """
    attempt = _attempt_of(table, f'{axis} record')
    return ControllerRecord(header=stamp(stamp_ns), trial=attempt.trial,
                            attempt=attempt.attempt, axis=axis, instance=instance, law=law,
                            sample_time=sample_time, skipped=list(skipped),
                            **{name: doubles(table.column(name))
                               for name in CONTROLLER_SERIES})


def _table(fields: Sequence[str], trial: int, attempt: int,
           columns: Sequence[Sequence[float]], source: str) -> RecordTable:
    """Return the record table of per-sample ``columns`` (the fields after the keys)."""
    lengths = {len(c) for c in columns}
    if len(lengths) > 1:
        raise RecordError(f'{source}: series of different lengths {sorted(lengths)}')
    samples = lengths.pop() if lengths else 0
    data = np.empty((samples, len(fields)))
    data[:, 0], data[:, 1], data[:, 2] = trial, attempt, np.arange(samples)
    for i, column in enumerate(columns, start=3):
        data[:, i] = np.asarray(column, dtype=float)
    return RecordTable(tuple(fields), data)


def plant_record_from_message(msg: PlantRecord, source: str) -> RecordTable:
    """Read a PlantRecord; RecordError names ``source`` if its axes are not x1, x2, y."""
    names = [series.axis for series in msg.axes]
    if names != list(api.AXES):
        raise RecordError(f'{source}: axes {names}, expected {list(api.AXES)}')
    by_axis = dict(zip(names, msg.axes))
    return _table(api.PLANT_RECORD_FIELDS, msg.trial, msg.attempt,
                  [getattr(by_axis[axis], field) for field, _ in PLANT_SERIES
                   for axis in api.AXES], source)


def controller_record_from_message(msg: ControllerRecord, source: str) -> RecordTable:
    """Read a ControllerRecord into the table of CONTROLLER_RECORD_FIELDS."""
    return _table(api.CONTROLLER_RECORD_FIELDS, msg.trial, msg.attempt,
                  [getattr(msg, name) for name in CONTROLLER_SERIES], source)


def check_record_origin(msg: PlantRecord | ControllerRecord, source: str, sample_time: float,
                        axis: str | None = None, instance: str | None = None,
                        mode: str | None = None) -> None:
    """
    Raise RecordError, naming ``source``, if a record is not of this run's configuration.

    Its sample time must be ``sample_time``, a ControllerRecord's axis ``axis``, its
    sender ``instance`` (the one that answered this attempt's reset) when that is known,
    and a PlantRecord's clock mode ``mode`` when given.
    """
    if mode is not None and msg.wall.mode != mode:
        raise RecordError(f'{source}: a record of clock mode {msg.wall.mode!r}, but this run '
                          f'is {mode!r}')
    if msg.sample_time != sample_time:
        raise RecordError(f'{source}: sample time {msg.sample_time!r} s, expected '
                          f'{sample_time!r} s (a record of another configuration)')
    if axis is not None and msg.axis != axis:
        raise RecordError(f'{source}: the record is of axis {msg.axis!r}, expected {axis!r}')
    if instance and msg.instance != instance:
        raise RecordError(f'{source}: sent by instance {msg.instance!r}, but this attempt was '
                          f'reset by instance {instance!r}')


def read_record_message(msg: PlantRecord | ControllerRecord, source: str, sample_time: float,
                        axis: str | None = None, instance: str | None = None,
                        mode: str | None = None):
    """
    Check where a whole-trial record comes from (:func:`check_record_origin`) and read it.

    Return ``(table, wall)``: ``wall`` is a PlantRecord's wall-clock figures and held samples
    per axis, or a ControllerRecord's skipped samples. RecordError names ``source``.
    """
    if isinstance(msg, PlantRecord):
        check_record_origin(msg, source, sample_time, None, instance, mode)
        return plant_record_from_message(msg, source), (wall_from_message(msg.wall),
                                                        held_from_message(msg, source))
    check_record_origin(msg, source, sample_time, axis, instance)
    return controller_record_from_message(msg, source), skipped_from_message(msg, source)


def trajectory_message(stamps_ns: np.ndarray, positions: np.ndarray,
                       velocities: np.ndarray) -> JointTrajectory:
    """Return the reference of a trial as a JointTrajectory of joints x1, x2, y."""
    points = []
    for t_ns, r, r_dot in zip(stamps_ns.tolist(), positions.tolist(), velocities.tolist()):
        points.append(JointTrajectoryPoint(
            positions=[r, r, r], velocities=[r_dot, r_dot, r_dot],
            time_from_start=Duration(sec=t_ns // 10**9, nanosec=t_ns % 10**9)))
    return JointTrajectory(joint_names=list(api.AXES), points=points)


def trajectory_arrays(msg: JointTrajectory, axis: str
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return (stamps in ns, r, r_dot) of one joint; ValueError if the message is unfit."""
    if list(msg.joint_names) != list(api.AXES):
        raise ValueError(f'joint names {list(msg.joint_names)}, expected {list(api.AXES)}')
    j = api.AXES.index(axis)
    stamps, r, r_dot = [], [], []
    for point in msg.points:
        if len(point.positions) != len(api.AXES) or len(point.velocities) != len(api.AXES):
            raise ValueError('a point without one position and one velocity per joint')
        stamps.append(point.time_from_start.sec * 10**9 + point.time_from_start.nanosec)
        r.append(point.positions[j])
        r_dot.append(point.velocities[j])
    return np.array(stamps, dtype=np.int64), np.array(r), np.array(r_dot)
