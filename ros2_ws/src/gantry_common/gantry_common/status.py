"""
The plant's trial status as a typed record, free of ROS.

It travels as a ``gantry_interfaces/TrialStatus`` on /gantry/trial_status and in the answer
of ``/gantry_sim/status`` (``gantry_interfaces/GetStatus``);
:func:`gantry_common.messages.status_to_message` and
:func:`~gantry_common.messages.status_from_message` are the one translation both ways.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

from gantry_common import interface as api
from gantry_common.attempt import AttemptId


@dataclass(frozen=True)
class TrialStatus:
    """The plant's trial state: which attempt, how far, which plant instance, what it refused."""

    state: str = api.STATE_IDLE
    trial: int = 0
    attempt: int = 0
    samples_done: int = 0
    instance: str = ''
    rejected: Mapping[str, int] = field(default_factory=dict)
    redelivered_commands: int = 0
    reason: str = ''

    @property
    def rejected_commands(self) -> int:
        """Return all refused commands, for any reason."""
        return sum(self.rejected.values())

    @property
    def attempt_id(self) -> AttemptId | None:
        """Return the attempt this status is about (None before the first reset)."""
        return AttemptId(self.trial, self.attempt) if self.trial >= 1 and self.attempt >= 1 \
            else None

    def is_for(self, attempt: AttemptId, instance: str | None = None) -> bool:
        """Return True if this status is about ``attempt`` (and that plant instance)."""
        return self.attempt_id == attempt and (instance is None or self.instance == instance)
