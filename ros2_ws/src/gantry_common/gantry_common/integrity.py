"""
Integrity of a trial's data, free of ROS: who may publish, and what one sample may say.

- :func:`foreign_publishers` compares the publishers that graph introspection reports
  on the guarded topics with the expected graph of :mod:`gantry_common.interface`.
  rclpy's MessageInfo carries no publisher GID on the pip wheels, so a message cannot be
  traced to its sender; the graph is checked before and after each trial instead.
- :class:`ParticipantBook` remembers which ROS nodes each DDS participant has hosted, so
  that a writer that comes back without its node information (a node stalled past its
  DDS lease, see below) is still known as the node it is.
- :class:`SampleLedger` keeps the content of every sample seen on a topic during one
  trial. The same content again is a redelivery (dropped and counted); other content
  for a sample already seen is a conflict, and the trial it belongs to cannot be kept.
"""

from __future__ import annotations

from typing import Hashable, Iterable, Mapping, NamedTuple, Sequence

from gantry_common.interface import expected_publishers

NEW = 'new'
REDELIVERY = 'redelivery'
CONFLICT = 'conflict'

ROOT_NAMESPACE = '/'
"""The graph's nodes live in the root namespace; a namesake elsewhere is foreign."""
UNKNOWN_NODE = '_NODE_NAME_UNKNOWN_'
"""rmw's name for an endpoint whose node is not known (yet, or at all: a non-ROS writer)."""
PARTICIPANT_PREFIX = 12
"""Bytes of an endpoint's GID that name its DDS participant (the RTPS GUID prefix)."""


class Publisher(NamedTuple):
    """One publisher on a topic, as graph introspection reports it."""

    node_name: str
    node_namespace: str
    gid: bytes = b''
    """The endpoint's GID (rmw ``endpoint_gid``); its first bytes name the participant."""

    @property
    def participant(self) -> bytes:
        """Return the GUID prefix of the participant that holds the writer (b'' if none)."""
        return self.gid[:PARTICIPANT_PREFIX]


class ParticipantBook:
    """
    The ROS nodes each DDS participant has been seen to host.

    A participant announces its nodes once, on ``ros_discovery_info`` (transient local).
    When a process stalls past the DDS lease (SIGSTOP, a long swap-in), every other
    participant drops it; when it continues, its writers are discovered again, but a
    reader that already holds that announcement's sequence number does not take it again,
    so the writers stay ``_NODE_NAME_UNKNOWN_`` until the node creates or destroys an
    entity. The book keeps what each participant was seen to host, so such a writer is
    known by its GUID prefix for the node it is. A writer of a participant never seen
    with a node (a non-ROS writer, or a new process not yet announced) stays unknown.
    """

    def __init__(self) -> None:
        """Start with no participant known."""
        self._nodes: dict[bytes, set[tuple[str, str]]] = {}

    def learn(self, observed: Mapping[str, Iterable[Publisher]]) -> None:
        """Note the node of every publisher whose node and participant are both known."""
        for publishers in observed.values():
            for publisher in publishers:
                if publisher.node_name != UNKNOWN_NODE and publisher.participant:
                    self._nodes.setdefault(publisher.participant, set()).add(
                        (publisher.node_name, publisher.node_namespace))

    def nodes_of(self, publisher: Publisher) -> frozenset[tuple[str, str]]:
        """Return the (name, namespace) of the nodes seen on ``publisher``'s participant."""
        if not publisher.participant:
            return frozenset()
        return frozenset(self._nodes.get(publisher.participant, ()))


def foreign_publishers(observed: Mapping[str, Sequence[tuple[str, str] | Publisher]],
                       expected: Mapping[str, frozenset[str]] | None = None,
                       book: ParticipantBook | None = None) -> list[str]:
    """
    Return one readable line per unexpected publisher; an empty list means clean.

    ``observed`` maps each guarded topic to the publishers on it: :class:`Publisher`, or
    plain ``(node_name, node_namespace)`` pairs. A publisher is unexpected when its node
    is not listed for the topic or lives in another namespace. Two publishers of one
    listed name pass: that is what a restarted node looks like until the DDS lease of the
    killed one expires (seconds to tens of seconds). A foreign node that takes a listed
    name is therefore not seen here; the samples it sends still meet the
    :class:`SampleLedger` checks.

    A publisher of no known node is unexpected unless ``book`` knows its participant as
    the host of a node listed for the topic (a node that came back after a stall past
    the DDS lease); then it is that node's.
    """
    expected = expected_publishers() if expected is None else expected
    problems = []
    for topic in sorted(expected):
        for publisher in observed.get(topic, ()):
            name, namespace = publisher[0], publisher[1]
            if name == UNKNOWN_NODE:
                hosts = book.nodes_of(Publisher(*publisher)) if book is not None else ()
                if not any(host in expected[topic] and space == ROOT_NAMESPACE
                           for host, space in hosts):
                    problems.append(unknown_writer_problem(topic, hosts))
            elif name not in expected[topic] or namespace != ROOT_NAMESPACE:
                full = namespace.rstrip('/') + '/' + name
                problems.append(f'{topic}: foreign publisher {full} (node {name!r}, '
                                f'namespace {namespace!r})')
    return problems


def unknown_writer_problem(topic: str, hosts: Iterable[tuple[str, str]]) -> str:
    """Return the line for a writer of no known node; ``hosts``: its participant's nodes."""
    names = sorted(space.rstrip('/') + '/' + host for host, space in hosts)
    if names:
        return (f'{topic}: a publisher of no known node, on the participant of '
                f'{", ".join(names)}, which does not publish here')
    return (f'{topic}: a publisher of no known node (a DDS writer without ROS node '
            'information, or one just discovered)')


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
