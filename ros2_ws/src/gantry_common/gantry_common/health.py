"""
The health a node reports on /diagnostics, free of ROS.

Each graph node publishes one ``diagnostic_msgs/DiagnosticStatus`` per second
(:data:`HEALTH_PERIOD`, a steady-clock timer, never on the per-sample path) in a
``DiagnosticArray`` on :data:`gantry_common.interface.DIAGNOSTICS`, which rqt_robot_monitor,
Foxglove's diagnostics panels and the diagnostic_aggregator read. A :class:`Health` is that
status before it becomes a message: a level (the DiagnosticStatus codes), a name
``<node>: <task>``, a message, a hardware id and key values as text. The three builders here
take what the plant, a controller and the manager already keep.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

from gantry_common import interface as api
from gantry_common.status import TrialStatus

OK, WARN, ERROR, STALE = 0, 1, 2, 3
"""The levels of diagnostic_msgs/DiagnosticStatus."""
HEALTH_PERIOD = 1.0
"""Seconds between two health reports of a node (steady clock)."""
HARDWARE_ID = 'h_gantry'
"""The stage's hardware id; a controller's is ``h_gantry/<axis>``, its carriage's drive."""


@dataclass(frozen=True)
class Health:
    """One node's health: a DiagnosticStatus without ROS."""

    level: int
    name: str
    message: str
    hardware_id: str
    values: tuple[tuple[str, str], ...]


def _text(value: object) -> str:
    """Return a key value as DiagnosticStatus carries it: text ('' for None)."""
    return '' if value is None else str(value)


def _values(pairs: Mapping[str, object]) -> tuple[tuple[str, str], ...]:
    return tuple((key, _text(value)) for key, value in pairs.items())


def plant_health(status: TrialStatus, samples_per_trial: int, clock: str,
                 overruns: Sequence[int] | None) -> Health:
    """
    Return the plant's health: the trial status, what it refused, the wall-clock overruns.

    WARN while the latest attempt is aborted or any command of it was refused, else OK.
    ``overruns`` per axis (None in lock-step: zeros).
    """
    counts = tuple(overruns) if overruns is not None else (0,) * len(api.AXES)
    level = WARN if status.state == api.STATE_ABORTED or status.rejected_commands else OK
    message = status.state + (f': {status.reason}' if status.reason else '')
    return Health(level, f'{api.PLANT_NODE}: trial', message, HARDWARE_ID, _values({
        'state': status.state, 'trial': status.trial, 'attempt': status.attempt,
        'samples_done': status.samples_done, 'samples_per_trial': samples_per_trial,
        'clock': clock, 'rejected_commands': status.rejected_commands,
        'redelivered_commands': status.redelivered_commands,
        **{f'overruns_{a}': n for a, n in zip(api.AXES, counts)},
        'instance': status.instance}))


def controller_health(axis: str, law: str, running: bool, trial: int | None,
                      attempt: int | None, next_sample: int, skipped: int,
                      redeliveries: int, fault: str | None, refused: str | None,
                      instance: str) -> Health:
    """
    Return a controller's health: its attempt, how far it is, what went wrong.

    ERROR once it found the running trial's data corrupt (``fault``: it asked the plant to
    abort), WARN while its memory or reference is refused (``refused``), else OK.
    """
    level = ERROR if fault else WARN if refused else OK
    state = 'running' if running else 'idle'
    message = fault or refused or (f'{state}, trial {trial} attempt {attempt}'
                                   if trial is not None else state)
    return Health(level, f'{api.controller_node(axis)}: law', message,
                  f'{HARDWARE_ID}/{axis}', _values({
                      'axis': axis, 'law': law, 'state': state, 'trial': trial,
                      'attempt': attempt, 'next_sample': next_sample, 'skipped': skipped,
                      'redelivered_states': redeliveries, 'fault': fault,
                      'refused': refused, 'instance': instance}))


def manager_health(trial: int | None, attempt: int | None, trials: int, records: int,
                   stale: int, record_problems: Sequence[str], failure: str) -> Health:
    """
    Return the manager's health: the attempt it runs and what its records said.

    ERROR once the experiment failed, WARN while a record of the attempt is refused, else OK.
    """
    level = ERROR if failure else WARN if record_problems else OK
    message = failure or (record_problems[0] if record_problems else
                          f'trial {trial} attempt {attempt} of {trials} trials'
                          if trial is not None else 'starting')
    return Health(level, f'{api.MANAGER_NODE}: experiment', message, HARDWARE_ID, _values({
        'trial': trial, 'attempt': attempt, 'trials': trials, 'records_received': records,
        'stale_messages': stale, 'record_problems': len(record_problems),
        'failure': failure}))
