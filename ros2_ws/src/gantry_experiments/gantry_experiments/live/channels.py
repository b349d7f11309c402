"""
What the live view serves to Foxglove: its channels, their schemas, the derived series.

Forwarded channels carry the graph's own CDR bytes unchanged, under the ROS topic name,
with a ``ros2msg`` schema (the same message definitions the bags record), so a layout
that reads them reads a finished run's bags too. Two channels are derived, in JSON:

- :data:`LIVE_TRIAL`: one message per finished trial, from the whole-trial records of
  the plant and the three controllers: arrays over the samples of ``k``, ``t`` (s),
  ``r``, ``x`` = (x1 + x2) / 2, ``y``, the Table II errors ``e_x`` = x - r,
  ``e_y`` = y - r, ``e_d`` = abs(x - y) / sqrt(2) (m), and ``s_<axis>`` (m/s),
  ``u_<axis>`` (A) of each axis. The records replace the per-sample diagnostics and
  reference topics, so this is where the live plots of the paper's figures come from.
- :data:`LIVE_TABLE2`: one message per iteration, the Table II indices of
  /gantry/trial_summary (``iteration`` and the metric keys of summary.json) as numbers.

ROS-free but for the message definitions, which come from the bags' typestore (the Jazzy
types and the gantry_interfaces .msg files of the install).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np

from gantry_common import interface as api
from gantry_common.records import RecordTable
from ilc_core.metrics import METRIC_KEYS

SAMPLE = 'sample'
"""A per-sample topic: subscribed best-effort, volatile (it may drop, never blocks)."""
LATCHED = 'latched'
"""A per-trial topic: subscribed reliable, transient-local (a late viewer still gets it)."""


@dataclass(frozen=True)
class Forwarded:
    """One ROS topic that the live view forwards unchanged."""

    topic: str
    msgtype: str
    kind: str


REBUILT = 'rebuilt'
"""A per-sample topic not subscribed: rebuilt at the trial's end from the records."""


FORWARDED = (
    Forwarded(api.JOINT_STATES, 'sensor_msgs/msg/JointState', SAMPLE),
    Forwarded(api.COMMAND, 'sensor_msgs/msg/JointState', REBUILT),
    *(Forwarded(api.diagnostics_topic(a), 'gantry_interfaces/msg/AxisDiagnostics', SAMPLE)
      for a in api.AXES),
    Forwarded(api.REFERENCE_TRAJECTORY, 'trajectory_msgs/msg/JointTrajectory', LATCHED),
    Forwarded(api.TRIAL_STATUS, 'gantry_interfaces/msg/TrialStatus', LATCHED),
    Forwarded(api.TRIAL_SUMMARY, 'std_msgs/msg/String', LATCHED),
    Forwarded(api.PLANT_RECORD, 'gantry_interfaces/msg/PlantRecord', LATCHED),
    *(Forwarded(api.record_topic(a), 'gantry_interfaces/msg/ControllerRecord', LATCHED)
      for a in api.AXES),
)
"""
Every topic the view serves under its ROS name, with its ROS type. /clock is not: the view
gets broadcast_time. The commands are not subscribed, so that the three command writes of
every sample (the loop's critical path) gain no reader: they are rebuilt, the same bytes,
from the controllers' records at the trial's end by :mod:`gantry_common.sample_messages`,
as the manager rebuilds them for the bag.
"""

LIVE_TRIAL = '/gantry/live/trial'
LIVE_TABLE2 = '/gantry/live/table2'

TRIAL_FIELDS = ('k', 't', 'r', 'x', 'y', 'e_x', 'e_y', 'e_d',
                *(f's_{a}' for a in api.AXES), *(f'u_{a}' for a in api.AXES))
"""The arrays of a :data:`LIVE_TRIAL` message, beside its ``trial`` number."""
TABLE2_FIELDS = ('iteration', *METRIC_KEYS)
"""The numbers of a :data:`LIVE_TABLE2` message."""


def _object_schema(title: str, description: str, properties: dict) -> dict:
    return {'title': title, 'description': description, 'type': 'object',
            'properties': properties}


TRIAL_SCHEMA = _object_schema(
    'gantry.LiveTrial', 'One finished trial, derived from its whole-trial records',
    {'trial': {'type': 'integer'},
     **{name: {'type': 'array', 'items': {'type': 'number'}} for name in TRIAL_FIELDS}})
TABLE2_SCHEMA = _object_schema(
    'gantry.TableII', 'The Table II indices of one iteration (SI units)',
    {'iteration': {'type': 'integer'},
     **{name: {'type': 'number'} for name in METRIC_KEYS}})


def effort_metadata(topic: str) -> dict[str, str] | None:
    """Return a channel's metadata: what ``effort`` holds (A on commands, N on states)."""
    meaning = api.EFFORT_MEANING.get(topic)
    return None if meaning is None else {'effort': meaning}


def ros2msg_definition(msgtype: str) -> bytes:
    """Return the full ``ros2msg`` definition of a type, as the bags record it."""
    from ilc_manager.bag_writer import typestore
    text, _ = typestore().generate_msgdef(msgtype, ros_version=2)
    return text.encode()


def trial_message(trial: int, k: np.ndarray, t: np.ndarray, r: np.ndarray,
                  positions: dict[str, np.ndarray], s: dict[str, np.ndarray],
                  u: dict[str, np.ndarray]) -> dict:
    """
    Return the :data:`LIVE_TRIAL` message of one trial from its per-sample columns.

    The errors are those of :mod:`ilc_core.metrics`, each sample before u(k) acts.
    """
    x = (positions['x1'] + positions['x2']) / 2.0
    y = positions['y']
    series = {'k': k, 't': t, 'r': r, 'x': x, 'y': y,
              'e_x': x - r, 'e_y': y - r, 'e_d': np.abs(x - y) / math.sqrt(2.0)}
    for axis in api.AXES:
        series[f's_{axis}'] = s[axis]
        series[f'u_{axis}'] = u[axis]
    message = {'trial': int(trial)}
    message.update({name: np.asarray(series[name], dtype=float).tolist()
                    for name in TRIAL_FIELDS})
    return message


def trial_series(plant: RecordTable, controllers: dict[str, RecordTable],
                 sample_time: float | None) -> dict:
    """
    Return the :data:`LIVE_TRIAL` message of one trial from its four records.

    ``t`` is k * ``sample_time``; without one (no reference trajectory seen yet) it is k.
    """
    k = plant.column('k')
    return trial_message(
        int(plant.column('trial')[0]), k, k * (sample_time or 1.0),
        controllers[api.AXES[0]].column('r'),
        {a: plant.column(f'pos_{a}') for a in api.AXES},
        {a: controllers[a].column('s') for a in api.AXES},
        {a: controllers[a].column('u') for a in api.AXES})


def series_message(trial: int, series: dict[str, np.ndarray]) -> dict:
    """Return the :data:`LIVE_TRIAL` message of one trial from its series file's columns."""
    return trial_message(trial, series['k'], series['t'], series['r'],
                         {a: series[f'pos_{a}'] for a in api.AXES},
                         {a: series[f'{a}_s'] for a in api.AXES},
                         {a: series[f'{a}_u'] for a in api.AXES})


def table2_row(summary_json: str) -> dict | None:
    """Return the :data:`LIVE_TABLE2` message of one /gantry/trial_summary, or None."""
    try:
        entry = json.loads(summary_json)
        row = {'iteration': int(entry['iteration'])}
        row.update({key: float(entry[key]) for key in METRIC_KEYS})
    except (ValueError, KeyError, TypeError):
        return None
    return row


class TrialAssembler:
    """Collect the four records of a trial; hand them over once all are of one attempt."""

    SOURCES = ('plant', *api.AXES)

    def __init__(self) -> None:
        """Start with no records."""
        self.records: dict[str, RecordTable] = {}

    def add(self, source: str, table: RecordTable
            ) -> tuple[RecordTable, dict[str, RecordTable]] | None:
        """Keep a record; return (plant, controllers) when the trial's set is complete."""
        self.records[source] = table
        attempts = {t.attempt_id for t in self.records.values()}
        if len(self.records) < len(self.SOURCES) or len(attempts) != 1:
            return None
        # Cleared, so that a trial run again (an aborted attempt) is shown again.
        records, self.records = self.records, {}
        return records['plant'], {a: records[a] for a in api.AXES}
