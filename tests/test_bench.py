"""
The benchmarks still run: bench/speed.py on a tiny configuration, and its console parser.

The bench reads the figures it reports from the console of the runs it starts; a change of
that console's format must fail here, not silently in the next ``make bench``.
"""

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from gantry_common import interface as api
from ilc_core.results import progress_line

BENCH = Path(__file__).resolve().parents[1] / 'bench'
sys.path.insert(0, str(BENCH))
import graph_speed  # noqa: E402

TINY_SAMPLES = 200
"""Samples per trial of the tiny configuration (0.2 s at 1 kHz)."""


def entry(iteration: int) -> dict:
    """Return a summary entry with every figure a progress line prints."""
    figures = {'iteration': iteration, 'rmse': 1e-5, 'maxae': 2e-5, 'maxae_ex': 3e-5,
               'maxae_ey': 4e-5}
    figures.update({f'tv_u_{axis}': 1.5 for axis in api.AXES})
    return figures


def test_elapsed_is_read_from_the_last_progress_line():
    """The parser finds the elapsed time of the runner's own progress lines, the last one."""
    text = '\n'.join(['gantry-experiment: graph backend', progress_line(entry(1), 2, 0.83),
                      progress_line(entry(2), 2, 1.74), ''])
    assert graph_speed.elapsed_from(text) == 1.74


def test_a_console_without_progress_lines_is_an_error():
    """A failed run (no progress line) is reported with the end of its console."""
    with pytest.raises(RuntimeError, match='no progress lines'):
        graph_speed.elapsed_from('gantry-experiment: the graph failed\n')


@pytest.mark.graph
def test_speed_bench_runs_on_a_tiny_configuration():
    """bench/speed.py --json on 2 short trials gives every figure, each finite and positive."""
    done = subprocess.run(
        [sys.executable, str(BENCH / 'speed.py'), '--json', '--trials', '2', '--repeats', '1',
         '--monte-carlo', '0', '--live-pairs', '0', '--wall-trials', '2',
         '--set', f'samples_per_trial:={TINY_SAMPLES}'],
        capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]
    figures = json.loads(done.stdout)
    for key in ('offline_pure_rtf', 'offline_compiled_rtf', 'graph_processes_rtf',
                'graph_one_process_rtf', 'rss_mb_total'):
        assert math.isfinite(figures[key]) and figures[key] > 0, key
    assert figures['dds_ops_per_sample'] > 0
    assert set(figures['wall_miss_rate']) == {'processes', 'composed', 'one_process'}
    for layout, rate in figures['wall_miss_rate'].items():
        assert 0.0 <= rate <= 1.0, layout
