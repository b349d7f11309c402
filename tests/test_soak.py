"""
The shortened soak that CI runs: back-to-back trials on the multi-process graph.

The full soak (100 default trials) is ``python bench/soak.py``; this runs the same code
on 20 short trials and asserts its guarantees.
"""

import sys
from pathlib import Path

import pytest

from gantry_experiments.cli import experiment as cli
from ilc_core import results

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'bench'))
import soak  # noqa: E402

pytestmark = pytest.mark.graph


def test_short_soak_loses_nothing_and_stays_bounded(tmp_path, domain_id):
    """20 trials: no missed or duplicated sample, every bag complete, memory bounded."""
    overrides = ['samples_per_trial:=300', 'timing.allow_short_trial:=true']
    report = soak.soak(20, tmp_path / 'soak', overrides, domain_id)
    assert report['status'] == 0 and report['summary_status'] == 'complete'
    assert report['completed'] == 20
    assert report['bad_entries'] == [] and report['incomplete_bags'] == []
    # A trial the watchdog aborted is run again; the numbers must not show it.
    offline = tmp_path / 'offline'
    assert cli.main(['--backend', 'offline', '--trials', '20', '--out', str(offline),
                     '--quiet', '--set', overrides[0], '--set', overrides[1]]) == 0
    expected = results.load_summary(offline)['iterations']
    got = results.load_summary(tmp_path / 'soak')['iterations']
    assert got == expected
    assert set(report['rss_mb']) == {'gantry_sim', 'gist_controller_x1', 'gist_controller_x2',
                                     'gist_controller_y', 'ilc_manager'}
    for name, (_, _, growth) in report['rss_mb'].items():
        assert growth <= soak.RSS_GROWTH_BOUND_MB, (name, growth)
