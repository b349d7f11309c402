"""The boundary study: each step changes one plant limit, and the first win is found."""

from __future__ import annotations

from gantry_experiments.studies import boundary, gains
from ilc_core.scenario_file import load_scenario

TINY = ['samples_per_trial:=300', 'timing.allow_short_trial:=true']


def test_first_win_is_the_first_step_with_the_factor():
    """first_win walks the steps in order and needs the whole factor."""
    worst = {0: (4.0, 4.0), 1: (3.0, 5.0), 2: (2.0, 4.5), 3: (1.0, 9.0), 4: (1.0, 1.0)}
    cells = [{'method': m, 'gains': 'tuned', 'limit': 'command_delay', 'value': float(d),
              'worst_maxae': v}
             for d, pair in worst.items() for m, v in zip(('a', 'b'), pair)]
    a, b = ('a', 'tuned'), ('b', 'tuned')
    assert boundary.first_win(cells, 'command_delay', a, b, 2.0) == 2.0
    assert boundary.first_win(cells, 'command_delay', a, b, 1.5) == 1.0
    assert boundary.first_win(cells, 'command_delay', a, b, 10.0) is None
    assert boundary.first_win(cells, 'mode_frequency', a, b, 2.0) is None
    assert boundary.first_win(cells, 'command_delay', a, ('b', 'tuned_ideal'), 2.0) is None


def test_each_step_runs_its_limit_with_the_tuned_gains():
    """A cell per method and step; the step's plant limit and the gain set are applied."""
    base = load_scenario(None, TINY)
    tuned = {'tuned': {'pid': gains.gain_set(base, 'pid', {'bandwidth': 20.0})},
             'tuned_ideal': {'st': gains.gain_set(base, 'st', {})}}
    seen = []

    class Recorder:
        def map(self, function, jobs, what):
            seen.extend(jobs)
            return [function(*job) for job in jobs[:2]]

    cells = boundary.run_boundary(base, ['pid'], tuned, 2, Recorder())
    steps = boundary.steps()
    assert len(seen) == len(steps)
    for (method, label, limit, value, scenario, trials), (step_limit, step_value, _) in zip(
            seen, steps):
        assert (method, label, limit, value, trials) == ('pid', 'tuned', step_limit,
                                                         step_value, 2)
        assert scenario.law == 'pid' and scenario.law_gains.bandwidth == 20.0
        got = getattr(scenario.plant, limit)
        assert (got if limit == 'command_delay' else got[0]) == value
    assert [(c['value'], c['gains']) for c in cells] == [(0.0, 'tuned'), (1.0, 'tuned')]
    assert all(c['status'] == 'complete' and c['worst_maxae'] > 0 for c in cells)
    assert cells[1]['worst_maxae'] != cells[0]['worst_maxae']  # the delay acts
