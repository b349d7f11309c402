"""
The benchmarks still run: bench/speed.py on a tiny configuration, and its console parser.

The bench reads the figures it reports from the console of the runs it starts; a change of
that console's format must fail here, not silently in the next ``make bench``.
"""

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from gantry_common import interface as api
from gantry_common.spec import ConfigError
from ilc_core.results import progress_line

BENCH = Path(__file__).resolve().parents[1] / 'bench'
sys.path.insert(0, str(BENCH))
import graph_speed  # noqa: E402
import learning_goal  # noqa: E402
import speed  # noqa: E402

TINY_SAMPLES = 200
"""Samples per trial of the tiny configuration (0.2 s at 1 kHz)."""
SHORT_TRIAL_ALLOWED = 'timing.allow_short_trial:=true'
"""A trial shorter than the move is refused unless asked for (the tiny one is)."""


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


def test_memory_is_read_as_pss_and_rss():
    """PSS splits the shared pages, so it is positive and at most the RSS of the process."""
    pss, rss = graph_speed.proc_memory(os.getpid())
    assert 0 < pss <= rss


def test_the_node_processes_are_the_children_or_the_process_itself():
    """A supervisor with children is measured by them; a lone process by itself."""
    with subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(30)']) as child:
        try:
            assert graph_speed.node_processes(os.getpid()) == [child.pid]
            assert graph_speed.node_processes(child.pid) == [child.pid]
        finally:
            child.kill()


def test_a_node_process_is_named_by_its_remapping():
    """A node started with ``-r __node:=NAME`` is NAME; the libraries it maps are found."""
    command = [sys.executable, '-c', 'import time; print("started", flush=True); time.sleep(30)',
               '--ros-args', '-r', '__node:=probe_node']
    with subprocess.Popen(command, stdout=subprocess.PIPE, text=True) as child:
        try:
            assert child.stdout.readline() == 'started\n'  # its final command line is set
            assert graph_speed.process_label(child.pid) == 'probe_node'
            interpreter = os.path.realpath(sys.executable)  # mapped as the program itself
            assert graph_speed.mapped_libraries(child.pid, (interpreter, 'no_such_lib')) == [
                interpreter]
        finally:
            child.kill()


def test_the_markdown_table_gives_min_and_median_of_every_figure():
    """The renderer names machine, loads and command, and formats each figure by its kind."""
    result = {'machine': '2 cores', 'command': 'python bench/speed.py --repeat 3',
              'repeat': 3, 'bags': 'mcap', 'variant': {}, 'load_average_at_start': [1, 2, 3],
              'figures': {
                  'offline_compiled_rtf': {'min': 279.04, 'median': 300.0, 'runs': []},
                  'one_process/wall/miss_rate': {'min': 0.0107, 'median': 0.02, 'runs': []},
                  'processes/lockstep/pss_mb': {'min': 480.4, 'median': 490.6, 'runs': []},
                  'composed/wall_maxae_it6_over_lockstep': {'min': None, 'median': None,
                                                            'runs': []}}}
    table = speed.markdown(result)
    assert 'Load average (1 min) at the start of each of the 3 passes: 1.00, 2.00, 3.00' in table
    assert '    python bench/speed.py --repeat 3' in table
    assert '| offline, compiled: real-time factor | 279.0× | 300.0× |' in table
    assert '| one process, wall: missed deadlines, worst axis | 1.07% | 2.00% |' in table
    assert '| five processes, lock-step: memory, PSS | 480 MB | 491 MB |' in table
    assert '| composed: MaxAE at iteration 6, wall / lock-step | — | — |' in table


@pytest.mark.graph
def test_speed_bench_runs_on_a_tiny_configuration():
    """bench/speed.py --json on 2 short trials gives every figure, each finite and positive."""
    done = subprocess.run(
        [sys.executable, str(BENCH / 'speed.py'), '--json', '--repeat', '1', '--trials', '2',
         '--offline-repeats', '1', '--monte-carlo', '0', '--live-pairs', '0',
         '--set', f'samples_per_trial:={TINY_SAMPLES}', '--set', SHORT_TRIAL_ALLOWED],
        capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]
    result = json.loads(done.stdout)
    assert result['bags'] == 'mcap' and len(result['load_average_at_start']) == 1
    figures = result['figures']
    for layout in ('processes', 'composed', 'one_process'):
        for clock in ('lockstep', 'wall'):
            for name in ('rtf', 'cpu_ms_per_sample', 'pss_mb', 'rss_mb'):
                value = figures[f'{layout}/{clock}/{name}']['min']
                assert math.isfinite(value) and value > 0, (layout, clock, name)
            assert figures[f'{layout}/{clock}/pss_mb']['min'] <= (
                figures[f'{layout}/{clock}/rss_mb']['min'])
        assert 0.0 <= figures[f'{layout}/wall/miss_rate']['min'] <= 1.0, layout
    for name in ('offline_pure_rtf', 'offline_compiled_rtf', 'dds_ops_per_sample'):
        assert figures[name]['min'] > 0, name
    assert speed.markdown(result).count('\n| ') == len(figures) + 2


@pytest.mark.graph
def test_node_memory_bench_names_every_process_and_what_it_loaded():
    """
    bench/node_memory.py on one short trial lists the five node processes with their memory.

    Each process's PSS is positive and at most its RSS, and the controllers of the packaged
    scenario (GIST) map neither scipy.signal nor scipy.stats (the law registry loads only the
    law a controller runs).
    """
    done = subprocess.run(
        [sys.executable, str(BENCH / 'node_memory.py'), '--json', '--repeat', '1',
         '--trials', '1', '--set', f'samples_per_trial:={TINY_SAMPLES}'],
        capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    result = json.loads(done.stdout)
    assert len(result['load_average_at_start']) == 1 and len(result['runs']) == 1
    processes = result['runs'][0]
    controllers = {api.controller_node(axis) for axis in api.AXES}
    assert controllers < set(processes) and len(processes) == 5, sorted(processes)
    for name, figures in processes.items():
        assert 0 < figures['pss_mb'] <= figures['rss_mb'], name
        assert set(figures['libraries']) <= set(graph_speed.LIBRARY_MARKERS), name
    for name in controllers:
        assert not {'scipy/signal', 'scipy/stats'} & set(processes[name]['libraries']), name
    assert 'python bench/node_memory.py --json --repeat 1' in result['command']


def test_learning_goal_bench_puts_the_design_on_the_pids_own_feedback(capsys):
    """PD-ILC with no learning is the fixed PID itself: every factor is 1; a feedback --set is
    refused, since the feedback is the packaged PID's."""
    tiny = ['--set', 'samples_per_trial:=300', '--set', SHORT_TRIAL_ALLOWED]
    assert learning_goal.main(['--law', 'pid_ilc', '--trials', '3', '--first', '2',
                               '--scenarios', 'realistic,delay_2', '--set',
                               'pid_ilc.learning_gain:=0', *tiny]) == 0
    rows = [line.split() for line in capsys.readouterr().out.splitlines()
            if line.startswith(('realistic ', 'delay_2 '))]
    assert [row[0] for row in rows] == ['realistic', 'delay_2']
    for row in rows:
        pid, design, factors = row[1:4], row[5:8], row[9:12]
        assert design == pid and factors == ['1.00'] * 3 and row[12] == 'complete'
        assert 10.0 < float(pid[1]) < 1000.0  # e_x of the 7.8 Hz PID, µm: a real run
    with pytest.raises(ConfigError, match='bandwidth'):
        learning_goal.main(['--law', 'pid_ilc', '--trials', '3', '--first', '2',
                            '--set', 'pid_ilc.bandwidth:=20', *tiny])


def test_learning_goal_bench_compares_every_law_with_the_same_pid(capsys):
    """GIST-ILC runs on its own fixed GST and is compared with the PID alone, as PD-ILC is; a
    gain file of another law is refused; --draws runs held-out draws, each named."""
    tiny = ['--set', 'samples_per_trial:=300', '--set', SHORT_TRIAL_ALLOWED]
    common = ['--trials', '2', '--first', '1', '--scenarios', 'realistic', *tiny]
    assert learning_goal.main(['--law', 'pid_ilc', *common]) == 0
    pid_ilc = [line.split() for line in capsys.readouterr().out.splitlines()
               if line.startswith('realistic ')]
    assert learning_goal.main(['--law', 'gist', '--gains', 'packaged', *common]) == 0
    out = capsys.readouterr().out
    gist = [line.split() for line in out.splitlines() if line.startswith('realistic ')]
    assert 'gist on the fixed gst of gst.yaml' in out
    assert gist[0][1:4] == pid_ilc[0][1:4] and gist[0][5:8] != pid_ilc[0][5:8]
    with pytest.raises(SystemExit):
        learning_goal.main(['--law', 'noilc', '--gains',
                            str(learning_goal.gain_file('pid', 'packaged')), *common])
    assert 'holds law pid, not noilc' in capsys.readouterr().err
    assert learning_goal.main(['--law', 'noilc', '--gains', 'packaged', '--draws', '2',
                               '--trials', '2', '--first', '1', *tiny]) == 0
    draws = [line for line in capsys.readouterr().out.splitlines() if line.startswith('draw ')]
    assert [line.split()[1] for line in draws] == ['0', '1']
    assert all(' samples, loop ' in line and ' Hz, force ' in line for line in draws)


def test_learning_goal_bench_gives_noilc_a_model_of_each_machine(capsys):
    """--model plant puts each scenario's limits in NO-ILC's model, --model identified the
    limits fitted to its measured response (naming them); both refused for other laws."""
    tiny = ['--set', 'samples_per_trial:=300', '--set', SHORT_TRIAL_ALLOWED]
    common = ['--law', 'noilc', '--gains', 'packaged', '--trials', '2', '--first', '2',
              '--scenarios', 'delay_2', *tiny]
    outs = {}
    for model in ('file', 'plant', 'identified'):
        assert learning_goal.main([*common, '--model', model]) == 0
        outs[model] = [line for line in capsys.readouterr().out.splitlines()
                       if line.startswith('delay_2 ')][0]
    assert outs['file'].split()[5:8] != outs['plant'].split()[5:8]  # delay 1 -> 2 in the model
    assert 'fitted: delay 2, loop 0 Hz, modes 0/0/0 Hz' in outs['identified']
    with pytest.raises(SystemExit):
        learning_goal.main(['--law', 'pid_ilc', '--model', 'plant', '--trials', '2',
                            '--first', '1'])
    assert "--model plant: sets a NO-ILC design model, not pid_ilc's" in capsys.readouterr().err
