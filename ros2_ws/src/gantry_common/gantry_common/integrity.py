"""
Integrity of a trial's data, free of ROS: who may publish, and what one sample may say.

- :func:`foreign_publishers` compares the publishers that graph introspection reports
  on the guarded topics with the expected graph of :mod:`gantry_common.interface`.
  rclpy's MessageInfo carries no publisher GID on the pip wheels, so a message cannot be
  traced to its sender; the graph is checked before and after each trial instead.
- :class:`SampleLedger` keeps the content of every sample seen on a topic during one
  trial. The same content again is a redelivery (dropped and counted); other content
  for a sample already seen is a conflict, and the trial it belongs to cannot be kept.
"""

from __future__ import annotations

from typing import Hashable, Mapping, Sequence

from gantry_common.interface import expected_publishers

NEW = 'new'
REDELIVERY = 'redelivery'
CONFLICT = 'conflict'

ROOT_NAMESPACE = '/'
"""The graph's nodes live in the root namespace; a namesake elsewhere is foreign."""
UNKNOWN_NODE = '_NODE_NAME_UNKNOWN_'
"""rmw's name for an endpoint whose node is not known (yet, or at all: a non-ROS writer)."""


def foreign_publishers(observed: Mapping[str, Sequence[tuple[str, str]]],
                       expected: Mapping[str, frozenset[str]] | None = None) -> list[str]:
    """
    Return one readable line per unexpected publisher; an empty list means clean.

    ``observed`` maps each guarded topic to the ``(node_name, node_namespace)`` of every
    publisher on it. A publisher is unexpected when its node is not listed for the topic
    or lives in another namespace. Two publishers of one listed name pass: that is what
    a restarted node looks like until the DDS lease of the killed one expires (seconds
    to tens of seconds). A foreign node that takes a listed name is therefore not seen
    here; the samples it sends still meet the :class:`SampleLedger` checks.
    """
    expected = expected_publishers() if expected is None else expected
    problems = []
    for topic in sorted(expected):
        for name, namespace in observed.get(topic, ()):
            if name == UNKNOWN_NODE:
                problems.append(f'{topic}: a publisher of no known node (a DDS writer '
                                'without ROS node information, or one just discovered)')
            elif name not in expected[topic] or namespace != ROOT_NAMESPACE:
                full = namespace.rstrip('/') + '/' + name
                problems.append(f'{topic}: foreign publisher {full} (node {name!r}, '
                                f'namespace {namespace!r})')
    return problems


class SampleLedger:
    """The content of every sample of one trial, per topic (or per topic and axis)."""

    def __init__(self) -> None:
        """Start a trial with nothing seen."""
        self._seen: dict[tuple[Hashable, int], object] = {}
        self._latest = -1  # the highest sample noted: nothing beyond it to forget
        self.redeliveries = 0

    def offer(self, key: Hashable, k: int, content: object) -> str:
        """
        Note sample k of ``key``; return :data:`NEW`, :data:`REDELIVERY` or :data:`CONFLICT`.

        Contents are compared with ``==``: pass the raw message bytes where they exist
        (a tuple of floats would take -0.0 for 0.0).
        """
        slot = (key, k)
        if slot not in self._seen:
            self._seen[slot] = content
            self._latest = max(self._latest, k)
            return NEW
        if self._seen[slot] == content:
            self.redeliveries += 1
            return REDELIVERY
        return CONFLICT

    def seen(self, key: Hashable, k: int) -> bool:
        """Return True if sample k of ``key`` has arrived."""
        return (key, k) in self._seen

    def content(self, key: Hashable, k: int) -> object:
        """Return what sample k of ``key`` said first (KeyError if it never came)."""
        return self._seen[(key, k)]

    def forget_from(self, k: int) -> None:
        """
        Forget every sample from k on (a sample that is begun again).

        Called as each sample begins, so the usual case, k beyond every sample noted, costs
        nothing: the scan (of the whole trial) runs only when there is something to forget.
        """
        if k > self._latest:
            return
        for slot in [s for s in self._seen if s[1] >= k]:
            del self._seen[slot]
        self._latest = max((s[1] for s in self._seen), default=-1)
