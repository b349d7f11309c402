"""TrialRecorder.problems: what keeps a recorded trial from being scored or learned from."""

import math

from gist_controller.laws import AxisOutput
from ilc_core.trial import TrialRecorder

N = 4


def full_recorder(commands: bool = True) -> TrialRecorder:
    """Return a recorder of N consistent samples (commands equal to the outputs' u)."""
    rec = TrialRecorder(1, N)
    if commands:
        rec.expect_commands()
    for k in range(N):
        rec.add_state(k, k * 1e-3, (0.1 * k, 0.2, 0.3), (0.0, 0.1, 0.2))
        rec.add_reference(k, 0.1 * k, 0.0)
        for j in range(3):
            u = 0.01 * (k + j)
            rec.add_output(k, j, AxisOutput(0.0, 0.0, 0.0, 0.0, u, 0.0, u))
            rec.add_command(k, j, u)
    return rec


def test_a_consistent_trial_has_no_problem():
    """Complete, finite, commands as sent: nothing to report, and it finishes."""
    rec = full_recorder()
    assert rec.problems() == []
    assert rec.finish().position.shape == (N, 3)


def test_missing_samples_are_reported():
    """A sample without its reference is incomplete."""
    rec = TrialRecorder(1, N)
    rec.add_state(0, 0.0, (0.0,) * 3, (0.0,) * 3)
    assert rec.problems() == [f'{N} of {N} samples incomplete']


def test_non_finite_values_are_reported_with_the_sample():
    """A NaN position at sample 2 is named."""
    rec = TrialRecorder(1, N)
    rec.expect_commands()
    good = full_recorder()
    for k in range(N):
        position = (math.nan, 0.2, 0.3) if k == 2 else (0.1 * k, 0.2, 0.3)
        rec.add_state(k, k * 1e-3, position, (0.0, 0.1, 0.2))
        rec.add_reference(k, 0.1 * k, 0.0)
        for j in range(3):
            rec.add_output(k, j, good._diag[k][j])
            rec.add_command(k, j, good._commands[k][j])
    (problem,) = rec.problems()
    assert 'non-finite position at sample 2' in problem


def test_a_command_other_than_the_output_is_reported():
    """The plant received u that no controller reported: the record is not kept."""
    rec = full_recorder()
    rec.add_command(3, 1, 99.0)
    (problem,) = rec.problems()
    assert 'command of x2 at sample 3 is 99.0' in problem

