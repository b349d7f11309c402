"""The integrity rules, free of ROS: foreign publishers and the sample ledger."""

from gantry_common import interface as api
from gantry_common.integrity import (CONFLICT, NEW, REDELIVERY, UNKNOWN_NODE, SampleLedger,
                                     foreign_publishers)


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
