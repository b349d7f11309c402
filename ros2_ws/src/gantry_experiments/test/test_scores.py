"""The score of a run: the worst MaxAE of e_d, e_x and e_y, which one judges, tv_u per axis."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gantry_experiments.studies import scores
from ilc_core.metrics import trial_metrics


def row(iteration: int, maxae: float, ex: float, ey: float) -> dict[str, float]:
    """Return one iteration's row with these MaxAE and a tv_u of 1, 2, 3 A on x1, x2, y."""
    return {'iteration': iteration, 'maxae': maxae, 'maxae_ex': ex, 'maxae_ey': ey,
            'tv_u': 6.0, 'tv_u_x1': 1.0, 'tv_u_x2': 2.0, 'tv_u_y': 3.0 + iteration}


def lagging_rows(lag: float, trials: int) -> list[dict[str, float]]:
    """Return rows of a stage whose three carriages all trail a ramp by ``lag`` (m)."""
    n = 200
    reference = np.linspace(0.0, 0.01, n)
    position = np.repeat((reference - lag)[:, None], 3, axis=1)
    m = trial_metrics(position, reference, np.zeros((n, 3)), np.zeros((n, 3)))
    return [{'iteration': i, **m, 'tv_u': 0.0} for i in range(1, trials + 1)]


def test_a_lag_common_to_both_axes_is_judged_by_the_tracking_error():
    """e_d cancels a common lag (0); e_x and e_y hold it; the verdict judges by e_x."""
    score = scores.run_score(lagging_rows(3e-6, 5))
    assert score.worst_maxae == 0.0
    assert score.worst_maxae_ex == pytest.approx(3e-6, rel=1e-12)
    assert score.worst_maxae_ey == pytest.approx(3e-6, rel=1e-12)
    assert score.judged_by == 'e_x'  # the first of the tied tracking errors
    assert score.worst_error == score.worst_maxae_ex


def test_each_error_is_its_own_worst_from_iteration_four_on():
    """Each error takes its own highest iteration >= FIRST_SCORED; tv_u is the last one's."""
    rows = [row(1, 9.0, 9.0, 9.0), row(2, 8.0, 8.0, 8.0), row(3, 7.0, 7.0, 7.0),
            row(4, 1.0, 5.0, 2.0), row(5, 3.0, 1.0, 6.0), row(6, 2.0, 4.0, 1.0)]
    score = scores.run_score(rows)
    assert (score.worst_maxae, score.worst_maxae_ex, score.worst_maxae_ey) == (3.0, 5.0, 6.0)
    assert score.judged_by == 'e_y' and score.worst_error == 6.0
    assert score.final_tv_u == {'x1': 1.0, 'x2': 2.0, 'y': 9.0}
    record = score.as_dict()
    assert record == {'worst_maxae': 3.0, 'worst_maxae_ex': 5.0, 'worst_maxae_ey': 6.0,
                      'worst_error': 6.0, 'judged_by': 'e_y', 'final_tv_u_x1': 1.0,
                      'final_tv_u_x2': 2.0, 'final_tv_u_y': 9.0}


def test_a_run_that_did_not_complete_scores_inf_and_is_judged_by_e_d():
    """A diverged run (or a non-finite MaxAE) is inf in every error; the judge names e_d."""
    rows = [row(i, 1.0, 1.0, 1.0) for i in range(1, 6)]
    score = scores.run_score(rows, complete=False)
    assert score.worst() == {'e_d': math.inf, 'e_x': math.inf, 'e_y': math.inf}
    assert score.judged_by == 'e_d'
    rows[4]['maxae_ey'] = math.nan
    assert scores.run_score(rows).worst_maxae_ey == math.inf
    assert scores.run_score(rows).judged_by == 'e_y'
    assert math.isnan(scores.run_score([]).final_tv_u['x1'])


def test_judged_by_names_the_highest_and_refuses_a_missing_error():
    """The highest error judges; ties go to e_d, then e_x; a missing error is named."""
    assert scores.judged_by({'e_d': 1.0, 'e_x': 2.0, 'e_y': 2.0}) == 'e_x'
    assert scores.judged_by({'e_d': 2.0, 'e_x': 2.0, 'e_y': 1.0}) == 'e_d'
    with pytest.raises(ValueError, match='e_y'):
        scores.judged_by({'e_d': 1.0, 'e_x': 2.0})
