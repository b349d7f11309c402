"""
Fig. 6 is readable (envelopes, s on its own scale), and the post-move creep of Fig. 5's e_x
is what docs/tools.md says: the relaxation of e to s/lambda on the sliding surface.
"""

from pathlib import Path

import numpy as np
import pytest

from gantry_experiments import report
from gantry_experiments.cli.experiment import main as experiment_main
from gantry_experiments.report import figures
from ilc_core.results import SERIES_DIR, read_series, series_file_name


def test_the_envelope_is_the_moving_min_mean_and_max():
    """An alternating 0, 1 signal: min 0, max 1 inside; the mean of each 3-sample window."""
    values = np.array([0.0, 1.0, 0.0, 1.0, 0.0])
    low, mean, high = figures.envelope(values, 3)
    assert low.tolist() == [0.0] * 5 and high.tolist() == [0.0, 1.0, 1.0, 1.0, 0.0][:0] + \
        [1.0] * 5
    assert np.allclose(mean, [1 / 3, 1 / 3, 2 / 3, 1 / 3, 1 / 3])  # the ends repeat an edge
    assert [a.tolist() for a in figures.envelope(values, 1)] == [values.tolist()] * 3


def run(out: Path, trials: int, *overrides: str) -> report.RunData:
    """Run ``trials`` offline trials with ``overrides`` into ``out``; return the loaded run."""
    args = [x for o in overrides for x in ('--set', o)]
    assert experiment_main(['--backend', 'offline', '--trials', str(trials), '--out', str(out),
                            '--quiet', *args]) == 0
    return report.load_run(out)


def test_fig6_draws_each_iteration_as_an_envelope_and_the_later_s_on_its_own_scale(tmp_path):
    """Columns: s of all, s of iterations after the first (own scale), u; bands per iteration."""
    loaded = run(tmp_path / 'run', 3, 'samples_per_trial:=400', 'timing.allow_short_trial:=true')
    selected = report.select_iterations(loaded.iterations)
    fig = figures.figure_sliding(loaded.records, selected)
    axes = np.array(fig.axes).reshape(3, 3)
    for row in range(3):
        first = loaded.records[selected[0]].diagnostic('s')[:, row]
        later = np.concatenate([loaded.records[i].diagnostic('s')[:, row]
                                for i in selected[1:]])
        low, high = axes[row, 1].get_ylim()
        assert low <= later.min() and later.max() <= high  # every later s is inside
        assert high - low < np.ptp(first)  # and the first's range does not set the scale
        assert len(axes[row, 1].collections) == len(selected) - 1
        assert len(axes[row, 2].collections) == len(selected)  # one band per iteration of u


LAMBDA = 5.0  # controller.lam of the packaged scenario


def test_the_post_move_creep_of_e_x_is_e_relaxing_to_the_mean_of_s_over_lambda(tmp_path):
    """
    After the move (t >= 1 s) iteration 6's s of X stays biased (mean about 9e-5 m/s, inside
    the hold band epsilon = 1e-3 m/s, where the learning pauses), and e_x follows
    e' = -lambda e + s: it relaxes with 1/lambda = 0.2 s towards mean(s) / lambda.
    """
    out = tmp_path / 'default'
    run(out, 6)
    series = read_series(out / SERIES_DIR / series_file_name(6))
    t = series['t']
    after = t >= 1.0
    e_x = ((series['pos_x1'] + series['pos_x2']) / 2 - series['r'])[after]
    s_x = ((series['x1_s'] + series['x2_s']) / 2)[after]
    bias = s_x.mean()
    assert 5e-5 < bias < 2e-4  # not zero, and well inside epsilon
    assert np.abs(s_x).max() < 2.5e-3  # chattering about the surface, no move left
    relaxed = bias / LAMBDA + (e_x[0] - bias / LAMBDA) * np.exp(-LAMBDA * (t[after] - 1.0))
    assert e_x[-1] > 2 * e_x[0] > 0  # the creep: e_x more than doubles after the move
    assert np.abs(e_x - relaxed).max() < 0.1 * abs(e_x[-1])
    assert bias / LAMBDA == pytest.approx(e_x[-1], rel=0.1)
