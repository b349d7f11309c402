"""The integrity rules, free of ROS: foreign publishers and the sample ledger."""

from gantry_common import interface as api
from gantry_common.integrity import (CONFLICT, NEW, REDELIVERY, UNKNOWN_NODE, ParticipantBook,
                                     Publisher, SampleLedger, foreign_publishers)


def clean_graph() -> dict:
    """Return what introspection shows of the expected graph, and nothing else."""
    observed = {}
    for node in api.expected_graph():
        for topic in node.publishes:
            observed.setdefault(topic, []).append((node.name, '/'))
    return observed


def test_the_expected_graph_is_clean():
    """Exactly the listed publishers: nothing to report."""
    assert foreign_publishers(clean_graph()) == []


def test_the_expected_graph_lists_every_guarded_topic_once_per_node():
    """Plant, three controllers and the manager; states only from the plant."""
    names = [n.name for n in api.expected_graph()]
    assert names == [api.PLANT_NODE, *map(api.controller_node, api.AXES), api.MANAGER_NODE]
    expected = api.expected_publishers()
    assert expected[api.JOINT_STATES] == {api.PLANT_NODE}
    assert expected[api.COMMAND] == set(map(api.controller_node, api.AXES))
    assert expected[api.MEMORY] == {api.MANAGER_NODE}
    assert expected[api.diagnostics_topic('y')] == {api.controller_node('y')}


def test_a_foreign_node_is_named_with_its_topic():
    """An unlisted node, a listed name elsewhere, a listed node on another's topic."""
    observed = clean_graph()
    observed[api.JOINT_STATES].append(('intruder', '/'))
    observed[api.COMMAND].append(('gist_controller_x1', '/other'))
    observed[api.MEMORY].append((api.PLANT_NODE, '/'))
    problems = foreign_publishers(observed)
    assert len(problems) == 3
    assert any(api.JOINT_STATES in p and '/intruder' in p for p in problems)
    assert any(api.COMMAND in p and '/other/gist_controller_x1' in p for p in problems)
    assert any(api.MEMORY in p and '/gantry_sim' in p for p in problems)


def test_a_restarted_node_is_not_foreign_but_an_unknown_writer_is():
    """Two endpoints of one listed name pass (a killed node's ghost); no name does not."""
    observed = clean_graph()
    observed[api.COMMAND].append(('gist_controller_y', '/'))
    assert foreign_publishers(observed) == []
    observed[api.PLANT_RECORD].append((UNKNOWN_NODE, '_NODE_NAMESPACE_UNKNOWN_'))
    (problem,) = foreign_publishers(observed)
    assert api.PLANT_RECORD in problem and 'no known node' in problem


def test_the_ledger_tells_redeliveries_from_conflicts():
    """Same content again: a counted redelivery; other content: a conflict."""
    ledger = SampleLedger()
    assert ledger.offer('a', 0, b'one') == NEW
    assert ledger.offer('a', 0, b'one') == REDELIVERY
    assert ledger.offer('a', 0, b'two') == CONFLICT
    assert ledger.offer('b', 0, b'two') == NEW     # another key
    assert ledger.offer('a', 1, b'two') == NEW     # another sample
    assert ledger.redeliveries == 1
    assert ledger.content('a', 0) == b'one'        # the first content stands
    assert ledger.offer('c', 0, (0.0,)) == NEW
    assert ledger.offer('c', 0, (-0.0,)) == REDELIVERY  # values compare by ==: pass bytes


def test_the_ledger_forgets_from_a_sample_on():
    """forget_from(k) drops samples k and later, keeps the earlier ones."""
    ledger = SampleLedger()
    for k in range(4):
        ledger.offer('a', k, k)
    ledger.forget_from(2)
    assert [ledger.seen('a', k) for k in range(4)] == [True, True, False, False]
    assert ledger.offer('a', 2, 'other') == NEW
    ledger.forget_from(3)  # beyond every sample noted: nothing goes
    assert [ledger.seen('a', k) for k in range(4)] == [True, True, True, False]
    ledger.offer('b', 5, 'late')  # another key further on counts too
    ledger.forget_from(4)
    assert not ledger.seen('b', 5) and ledger.seen('a', 2)
    ledger.forget_from(0)
    assert not any(ledger.seen(key, k) for key in 'ab' for k in range(6))
    assert ledger.offer('a', 0, 'again') == NEW


PLANT_PARTICIPANT = bytes(range(12))
CONTROLLERS_PARTICIPANT = bytes(range(100, 112))


def endpoint(participant: bytes, entity: int) -> bytes:
    """Return an endpoint GID: the participant's 12-byte prefix, then its entity id."""
    return participant + entity.to_bytes(4, 'big')


def seen(name: str, participant: bytes, entity: int, namespace: str = '/') -> Publisher:
    """Return a publisher as introspection reports it, with its GID."""
    return Publisher(name, namespace, endpoint(participant, entity))


def test_a_writer_that_lost_its_node_is_known_by_its_participant():
    """After a stall past the lease, a known participant's writer is still its node's."""
    book = ParticipantBook()
    book.learn({api.JOINT_STATES: [seen(api.PLANT_NODE, PLANT_PARTICIPANT, 1)],
                api.COMMAND: [seen(api.controller_node(a), CONTROLLERS_PARTICIPANT, i)
                              for i, a in enumerate(api.AXES)]})
    observed = clean_graph()
    # The plant's writers come back without node information: the same participant.
    observed[api.JOINT_STATES] = [Publisher(UNKNOWN_NODE, '_NODE_NAMESPACE_UNKNOWN_',
                                            endpoint(PLANT_PARTICIPANT, 7))]
    assert foreign_publishers(observed, book=book) == []
    # Without the book (or with another participant) it is unknown, as before.
    assert 'no known node' in foreign_publishers(observed)[0]
    observed[api.JOINT_STATES].append(Publisher(UNKNOWN_NODE, '', endpoint(bytes(12), 1)))
    (problem,) = foreign_publishers(observed, book=book)
    assert api.JOINT_STATES in problem and 'no known node' in problem


def test_a_known_participant_is_still_refused_on_a_topic_its_nodes_do_not_publish():
    """The controllers' participant writing the plant's states is named, not let through."""
    book = ParticipantBook()
    book.learn({api.COMMAND: [seen('gist_controller_x1', CONTROLLERS_PARTICIPANT, 1),
                              seen('gist_controller_y', CONTROLLERS_PARTICIPANT, 2)]})
    observed = clean_graph()
    observed[api.JOINT_STATES].append(Publisher(UNKNOWN_NODE, '',
                                                endpoint(CONTROLLERS_PARTICIPANT, 9)))
    (problem,) = foreign_publishers(observed, book=book)
    assert problem.startswith(api.JOINT_STATES)
    assert '/gist_controller_x1, /gist_controller_y' in problem
    # The composed participant hosts all three controllers: any of them may command.
    observed = clean_graph()
    observed[api.COMMAND].append(Publisher(UNKNOWN_NODE, '', endpoint(CONTROLLERS_PARTICIPANT,
                                                                     3)))
    assert foreign_publishers(observed, book=book) == []


def test_the_book_learns_only_named_nodes_and_never_a_namesake_elsewhere():
    """Unknown writers teach nothing; a participant seen in another namespace stays foreign."""
    book = ParticipantBook()
    other = bytes(range(50, 62))
    book.learn({api.COMMAND: [Publisher(UNKNOWN_NODE, '', endpoint(other, 1)),
                              seen('gist_controller_x1', PLANT_PARTICIPANT, 1, '/other')]})
    assert book.nodes_of(Publisher(UNKNOWN_NODE, '', endpoint(other, 2))) == frozenset()
    assert book.nodes_of(Publisher(UNKNOWN_NODE, '')) == frozenset()
    observed = clean_graph()
    observed[api.COMMAND].append(Publisher(UNKNOWN_NODE, '', endpoint(PLANT_PARTICIPANT, 5)))
    (problem,) = foreign_publishers(observed, book=book)
    assert '/other/gist_controller_x1' in problem
