"""
The garbage collector's policy of a node process: no collection inside a trial.

A full collection in a controller process (numba and scipy loaded) takes about 0.1 s, longer
than a hundred samples at 1 kHz. So every node freezes what its start-up built
(:func:`freeze_startup`: the collector never scans it again), and the plant and the
controllers hold the collector off while a trial runs: each enters a trial when its trial
starts and leaves it when the trial ends (done, aborted or superseded). The collector is
disabled while any owner of the process is inside a trial (several nodes share one process
in the composed and one-process layouts) and collects, then runs again, once the last has
left. Collections that run inside a trial all the same (an explicit ``gc.collect()``, or a
library that enables the collector) are counted through ``gc.callbacks``.

ROS-free: the nodes call it; tests drive it directly.
"""

from __future__ import annotations

import gc
import threading


def freeze_startup() -> None:
    """Collect once, then move every object the start-up made out of the collector's reach."""
    gc.collect()
    gc.freeze()


class TrialCollector:
    """
    Holds the collector off while any of its owners is inside a trial, and counts.

    ``enter(owner)`` and ``leave(owner)`` are idempotent per owner: entering twice is one
    entry, leaving a trial never entered does nothing. :meth:`collections_since` gives an
    owner the collections that ran inside trials since it entered.
    """

    def __init__(self) -> None:
        """Start with no owner inside a trial, the collector as the process has it."""
        self._lock = threading.Lock()
        self._inside: dict[object, int] = {}
        self._was_enabled = gc.isenabled()
        self._holding = False  # the collector is disabled by this object
        self._counted = 0
        self._installed = False

    @property
    def in_trial(self) -> bool:
        """Return True while any owner is inside a trial."""
        return bool(self._inside)

    @property
    def collections_in_trials(self) -> int:
        """Return the collections counted inside trials since this object was made."""
        return self._counted

    def enter(self, owner: object) -> None:
        """Mark ``owner`` inside a trial; the first one in disables the collector."""
        with self._lock:
            if owner in self._inside:
                return
            if not self._holding:
                self._install()
                self._was_enabled = gc.isenabled()
                self._holding = True
                gc.disable()
            self._inside[owner] = self._counted

    def leave(self, owner: object) -> int:
        """
        Mark ``owner`` out of its trial; return the collections inside trials since it entered.

        The last one out collects and restores the collector as it was (enabled, normally).
        """
        with self._lock:
            entered_at = self._inside.pop(owner, None)
            if entered_at is None:
                return 0
            counted = self._counted - entered_at
            if self._inside:
                return counted
        gc.collect()  # outside the lock: a collection may run finalizers that enter again
        with self._lock:
            if not self._inside and self._holding:
                self._holding = False
                if self._was_enabled:
                    gc.enable()
        return counted

    def clear(self) -> None:
        """Let every owner out (their nodes are gone): collect and restore the collector."""
        for owner in list(self._inside):
            self.leave(owner)

    def collections_since(self, owner: object) -> int:
        """Return the collections inside trials since ``owner`` entered (0 when outside)."""
        with self._lock:
            entered_at = self._inside.get(owner)
            return 0 if entered_at is None else self._counted - entered_at

    def _install(self) -> None:
        if not self._installed:
            gc.callbacks.append(self._on_collection)
            self._installed = True

    def _on_collection(self, phase: str, info: dict) -> None:
        # Called with the interpreter lock held, inside the collection: no locking here.
        if phase == 'start' and self._inside:
            self._counted += 1


TRIALS = TrialCollector()
"""The process's one collector policy: every node of a process shares it."""
