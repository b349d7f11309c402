"""
Which attempt of which trial a message belongs to, free of ROS.

The manager runs each trial as one or more attempts (an aborted attempt is run again from
the same m_i). Its announcement names the trial and the attempt; every reset, start,
status and whole-trial record names the attempt it belongs to, so a message of an earlier
attempt that arrives late (a node that was stalled, a record still in flight) is
recognised as stale, ignored and counted, and is never taken for the current attempt.

The manager is the one authority: a node resets for the attempt announced last (a reset or
start request names its attempt, and one for another attempt than the announced one is
refused until the announcement arrives), and a reset for another attempt than the one it
runs always wins over it (the manager has given up on that one). Only a late repeat of the
reset of the attempt already running is refused, so that a duplicated request can never
restart a trial midway.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, order=True)
class AttemptId:
    """One attempt of one trial: both count from 1."""

    trial: int
    attempt: int = 1

    def __post_init__(self) -> None:
        """Refuse numbers that no attempt has."""
        for name in ('trial', 'attempt'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f'{name} = {value!r}: must be an integer >= 1')

    def __str__(self) -> str:
        """Return ``trial T attempt A``."""
        return f'trial {self.trial} attempt {self.attempt}'

    def answer(self, text: str) -> str:
        """Return a service answer about this attempt: ``trial T attempt A: text``."""
        return f'{self}: {text}'


NO_ATTEMPT = 'the request names no attempt (trial and attempt count from 1); refused'
"""The answer to a request whose trial or attempt is 0."""


def not_announced(requested: AttemptId | None, announced: AttemptId | None) -> str:
    """Return why a request for ``requested`` waits: another attempt (or none) is announced."""
    if requested is None:
        return NO_ATTEMPT
    held = f'{announced} is announced' if announced is not None else 'no trial is announced'
    return f'{requested} asked for, but {held} here; retry once the announcement has arrived'
