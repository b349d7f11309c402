"""
The graph's message shapes, in one place: sample layouts and the typed trial status.

- The per-sample JointState layouts (states, reference, one per axis for commands, the
  diagnostics), precompiled for :mod:`gantry_common.cdr`: every node encodes and decodes
  with these, so a shape is declared once.
- The trial status (:class:`gantry_common.status.TrialStatus`) as the DiagnosticStatus
  of /gantry/trial_status, both ways.
"""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

from gantry_common import interface as api
from gantry_common.cdr import JointStateLayout
from gantry_common.status import TrialStatus

STATE_LAYOUT = JointStateLayout(api.AXES, 3, 3, 3)
"""/gantry/joint_states: position, velocity, effort (applied force) of x1, x2, y."""
REFERENCE_LAYOUT = JointStateLayout(api.AXES, 3, 3)
"""/gantry/reference: r in position, r_dot in velocity, per axis."""
COMMAND_LAYOUTS = tuple(JointStateLayout((axis,), 0, 0, 1) for axis in api.AXES)
"""/gantry/command, one per axis in axis order: name [axis], effort [u]."""
DIAGNOSTICS_LAYOUT = JointStateLayout(api.DIAGNOSTIC_FIELDS, len(api.DIAGNOSTIC_FIELDS))
"""/gantry/<axis>/diagnostics: the law's internals by name, values in position."""

LEVELS = {api.STATE_IDLE: DiagnosticStatus.OK, api.STATE_READY: DiagnosticStatus.OK,
          api.STATE_RUNNING: DiagnosticStatus.OK, api.STATE_DONE: DiagnosticStatus.OK,
          api.STATE_ABORTED: DiagnosticStatus.ERROR}


def status_message(node: str, level: bytes, message: str,
                   values: dict[str, object]) -> DiagnosticStatus:
    """Return a DiagnosticStatus with string key-values."""
    return DiagnosticStatus(level=level, name=node, message=message, hardware_id=node,
                            values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])


def status_values(msg: DiagnosticStatus) -> dict[str, str]:
    """Return the key-values of a DiagnosticStatus as a dict."""
    return {kv.key: kv.value for kv in msg.values}


def status_to_message(status: TrialStatus) -> DiagnosticStatus:
    """Return the DiagnosticStatus published on /gantry/trial_status."""
    return status_message(api.PLANT_NODE, LEVELS.get(status.state, DiagnosticStatus.ERROR),
                          status.reason or status.state, status.to_values())


def status_from_message(msg: DiagnosticStatus) -> TrialStatus:
    """Read a /gantry/trial_status message (its text is the reason)."""
    return TrialStatus.from_values(status_values(msg), msg.message)
