"""The collector policy: off inside trials, collecting between them, counted, nestable."""

import gc

import pytest

from gantry_common.collector import TrialCollector, freeze_startup


class Cycle:
    """An object in a reference cycle with itself: only the collector frees it."""

    def __init__(self) -> None:
        """Refer to itself."""
        self.me = self


@pytest.fixture
def collector():
    """A fresh policy, with the collector enabled before and restored after the test."""
    was_enabled = gc.isenabled()
    gc.enable()
    policy = TrialCollector()
    yield policy
    gc.callbacks[:] = [c for c in gc.callbacks if c != policy._on_collection]
    if was_enabled:
        gc.enable()
    else:
        gc.disable()


def test_inside_a_trial_the_collector_is_off_and_back_on_after(collector):
    """Entering disables the automatic collector; the last one out enables it again."""
    collector.enter('plant')
    assert not gc.isenabled() and collector.in_trial
    collector.leave('plant')
    assert gc.isenabled() and not collector.in_trial


def test_leaving_collects_what_the_trial_left(collector):
    """Garbage in cycles made inside the trial survives it and is freed when it ends."""
    collector.enter('plant')
    before = len(gc.get_objects())
    for _ in range(2000):
        Cycle()
    assert len(gc.get_objects()) >= before + 2000  # nothing collected inside
    collector.leave('plant')
    assert sum(isinstance(o, Cycle) for o in gc.get_objects()) == 0


def test_collections_inside_a_trial_are_counted_per_owner(collector):
    """An explicit collection inside counts for every owner inside; none outside counts."""
    gc.collect()
    assert collector.collections_in_trials == 0
    collector.enter('plant')
    gc.collect()
    collector.enter('x1')
    gc.collect()
    gc.collect()
    assert collector.collections_since('x1') == 2
    assert collector.leave('plant') == 3
    assert collector.leave('x1') == 2
    assert collector.collections_in_trials == 3
    gc.collect()  # between trials: not counted
    assert collector.collections_in_trials == 3
    assert collector.collections_since('plant') == 0


def test_nested_owners_keep_it_off_until_the_last_leaves(collector):
    """Several nodes of one process: the collector stays off while any is inside."""
    collector.enter('plant')
    collector.enter('x1')
    collector.enter('x1')  # entering twice is one entry
    collector.leave('plant')
    assert not gc.isenabled() and collector.in_trial
    collector.leave('x1')
    assert gc.isenabled() and not collector.in_trial


def test_leaving_a_trial_never_entered_does_nothing(collector):
    """A reset without a running trial, or a second end, changes nothing."""
    assert collector.leave('plant') == 0
    collector.enter('x1')
    collector.leave('x1')
    assert collector.leave('x1') == 0
    assert gc.isenabled()


def test_a_collector_disabled_before_stays_disabled(collector):
    """The policy restores what it found: a process that ran without collection keeps it so."""
    gc.disable()
    collector.enter('plant')
    collector.leave('plant')
    assert not gc.isenabled()


def test_freezing_moves_the_start_up_out_of_reach():
    """After freeze_startup the objects made so far are in the permanent generation."""
    kept = [Cycle() for _ in range(10)]
    try:
        freeze_startup()
        assert gc.get_freeze_count() >= len(kept)
    finally:
        gc.unfreeze()
