"""
Tests of gantry-report: the figures and the Table II numbers of a results folder.

A small offline run (3 trials of 400 samples) is made once per module; the report is drawn
from it, and from a synthetic bags/ folder written from the same series the way the manager
node writes a graph bag. The Markdown table writes every number as ``%.6e``; the test
compares each cell with the summary.json value formatted the same way, so the two are equal
to seven significant digits.
"""

import json
import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from gantry_common.cdr import JointStateLayout
from gantry_common.interface import (AXES, DIAGNOSTIC_FIELDS, JOINT_STATES, REFERENCE,
                                     TRIAL_SUMMARY, diagnostics_topic)
from gantry_common.sample_messages import AXIS_DIAGNOSTICS, encode_axis_diagnostics
from gantry_experiments import report
from gantry_experiments.cli import report as report_cli
from gantry_experiments.cli.experiment import main as experiment_main
from ilc_core.metrics import METRIC_KEYS
from ilc_core.results import (BAGS_DIR, SERIES_DIR, SUMMARY, bag_name, load_summary,
                              read_series, series_file_name)

TRIALS = 3
SAMPLES = 400
PNG_SIGNATURE = b'\x89PNG\r\n\x1a\n'


@pytest.fixture(scope='module')
def run_dir(tmp_path_factory) -> Path:
    """
    Return a fresh results folder of a small offline run.
    """
    out = tmp_path_factory.mktemp('report') / 'run'
    code = experiment_main(['--backend', 'offline', '--trials', str(TRIALS), '--out', str(out),
                            '--quiet', '--set', f'samples_per_trial:={SAMPLES}', '--set',
                            'timing.allow_short_trial:=true'])
    assert code == 0
    return out


@pytest.fixture(scope='module')
def reported(run_dir) -> Path:
    """
    Write the report of the offline run; return the path of report.md.
    """
    return report.write_report(run_dir)


def parse_table(text: str) -> dict[int, dict[str, float]]:
    """
    Return {iteration: {metric key: value}} from the report's Markdown table.
    """
    lines = [line for line in text.splitlines() if line.startswith('| ')]
    header = [cell.strip() for cell in lines[0].strip('|').split('|')]
    labels = dict((label, key) for key, label in report.TABLE_COLUMNS)
    assert header[0] == 'Iteration'
    assert set(lines[1].replace('|', '').split()) == {'---:'}
    keys = [labels[cell] for cell in header[1:]]
    table = {}
    for line in lines[2:]:
        cells = [cell.strip() for cell in line.strip('|').split('|')]
        table[int(cells[0])] = {key: float(cell) for key, cell in zip(keys, cells[1:])}
    return table


def check_png(path: Path) -> None:
    """
    Assert that ``path`` is a readable, non-blank PNG of a reasonable size.
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.image

    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE, f'{path.name}: not a PNG'
    assert len(data) > 10_000, f'{path.name}: suspiciously small ({len(data)} bytes)'
    pixels = matplotlib.image.imread(path)
    assert pixels.ndim == 3 and pixels.shape[0] > 300 and pixels.shape[1] > 400
    assert float(np.var(pixels[..., :3])) > 1e-3, f'{path.name}: blank image'


def assert_table_equals(text: str, metrics: dict[int, dict[str, float]]) -> None:
    """
    Assert that the report's table holds ``metrics`` rounded as NUMBER_FORMAT.
    """
    table = parse_table(text)
    assert sorted(table) == sorted(metrics)
    for iteration, values in metrics.items():
        assert set(table[iteration]) == set(METRIC_KEYS)
        for key in METRIC_KEYS:
            expected = float(report.NUMBER_FORMAT % values[key])
            assert table[iteration][key] == expected, (iteration, key)
            assert math.isclose(table[iteration][key], values[key], rel_tol=1e-6)


def test_report_renders_every_figure(run_dir, reported):
    """
    report.md exists, links every figure, and every figure is a real PNG.
    """
    assert reported == run_dir / report.REPORT
    text = reported.read_text()
    for name in report.FIGURES.values():
        assert f']({name})' in text
        check_png(run_dir / name)
    assert 'Iterations in Figs. 5 and 6: 1, 2, 3' in text
    assert 'agree with the table' in text


def test_table_equals_summary(run_dir, reported):
    """
    The Markdown table's numbers are summary.json's, iteration for iteration.
    """
    summary = load_summary(run_dir)
    metrics = {e['iteration']: {k: e[k] for k in METRIC_KEYS} for e in summary['iterations']}
    assert sorted(metrics) == list(range(1, TRIALS + 1))
    assert_table_equals(reported.read_text(), metrics)


@pytest.mark.parametrize('count, expected', [
    (1, [1]), (2, [1, 2]), (3, [1, 2, 3]), (4, [1, 3, 4]), (5, [1, 3, 5]),
    (6, [1, 4, 6]), (8, [1, 4, 6]),
])
def test_select_iterations(count, expected):
    """
    Iterations 1, 4, 6 when present, else the first, a middle one and the last.
    """
    assert report.select_iterations(range(1, count + 1)) == expected


def test_select_iterations_of_a_partial_run():
    """
    A run that lacks iteration 4 falls back to first, middle and last.
    """
    assert report.select_iterations([1, 2, 3, 5, 6, 7]) == [1, 5, 7]
    with pytest.raises(ValueError):
        report.select_iterations([])


def test_figure_functions_are_pure(run_dir):
    """
    The figure functions return Figures with labelled axes, and write nothing.
    """
    before = sorted(p.name for p in run_dir.iterdir())
    run = report.load_run(run_dir)
    figures = report.make_figures(run)
    assert set(figures) == set(report.FIGURES)
    for fig in figures.values():
        for ax in fig.axes:
            if ax.get_label() == '<colorbar>':
                assert ax.get_ylabel()
                continue
            assert ax.get_ylabel(), ax.get_title()
            assert ax.get_legend() is not None, ax.get_title()
        assert fig.axes[-1].get_xlabel() or fig.axes[-2].get_xlabel()
    for key in ('error_convergence', 'sliding_convergence'):
        assert all(ax.get_yscale() == 'log' for ax in figures[key].axes)
    assert sorted(p.name for p in run_dir.iterdir()) == before


def write_graph_bags(source: Path, target: Path, storage: str = 'mcap') -> None:
    """
    Write target/bags/trial_NNNN like the manager node does, from source's series.

    Per sample: /gantry/joint_states (x1, x2, y: position, velocity, effort), /gantry/reference
    (r and r_dot per axis), /gantry/<axis>/diagnostics (AxisDiagnostics, s..u), all
    stamped k * Ts; then one /gantry/trial_summary (JSON of the iteration entry) at N * Ts.
    """
    from ilc_manager.bag_writer import TrialBagWriter, typestore

    store = typestore()
    string_type = store.types['std_msgs/msg/String']

    summary = load_summary(source)
    ts_ns = int(round(summary['config']['sample_time'] * 1e9))
    state = JointStateLayout(AXES, 3, 3, 3)
    ref = JointStateLayout(AXES, 3, 3)
    (target / BAGS_DIR).mkdir(parents=True)
    for entry in summary['iterations']:
        trial = entry['iteration']
        cols = read_series(source / SERIES_DIR / series_file_name(trial))
        n = cols['k'].size
        with TrialBagWriter(target / BAGS_DIR / bag_name(trial), storage) as bag:
            bag.add_topic(JOINT_STATES, 'sensor_msgs/msg/JointState')
            bag.add_topic(REFERENCE, 'sensor_msgs/msg/JointState')
            for axis in AXES:
                bag.add_topic(diagnostics_topic(axis), AXIS_DIAGNOSTICS)
            bag.add_topic(TRIAL_SUMMARY, 'std_msgs/msg/String', 'transient_local')
            for k in range(n):
                stamp = k * ts_ns
                bag.write(JOINT_STATES, stamp, state.encode(
                    stamp, [cols[f'pos_{a}'][k] for a in AXES],
                    [cols[f'vel_{a}'][k] for a in AXES], [0.0] * 3), canonical=True)
                bag.write(REFERENCE, stamp, ref.encode(
                    stamp, [cols['r'][k]] * 3, [cols['r_dot'][k]] * 3), canonical=True)
                for axis in AXES:
                    bag.write(diagnostics_topic(axis), stamp, encode_axis_diagnostics(
                        stamp, axis, [cols[f'{axis}_{f}'][k] for f in DIAGNOSTIC_FIELDS]),
                        canonical=True)
            summary_cdr = store.serialize_cdr(string_type(data=json.dumps(entry)),
                                              'std_msgs/msg/String')
            bag.write(TRIAL_SUMMARY, n * ts_ns, bytes(summary_cdr))


@pytest.fixture(scope='module')
def bag_dir(run_dir, tmp_path_factory) -> Path:
    """
    Return a graph-like folder: summary.json and bags/, no series/.
    """
    target = tmp_path_factory.mktemp('bags') / 'run'
    target.mkdir()
    shutil.copy(run_dir / SUMMARY, target / SUMMARY)
    write_graph_bags(run_dir, target)
    return target


def test_bags_give_the_same_data(run_dir, bag_dir):
    """
    Loading the bags gives the series' samples and summary.json's indices exactly.
    """
    from_series = report.load_run(run_dir)
    from_bags = report.load_run(bag_dir, from_bags=True)
    assert from_bags.source == 'bags'
    assert from_bags.iterations == from_series.iterations
    for i in from_series.iterations:
        a, b = from_series.records[i], from_bags.records[i]
        for name in ('time', 'reference', 'reference_rate', 'position', 'velocity',
                     'diagnostics'):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
        assert from_bags.metrics[i] == from_series.metrics[i]


def test_report_from_bags(run_dir, bag_dir, capsys):
    """
    gantry-report --from-bags draws every figure and the table of the bag summaries.
    """
    assert report_cli.main([str(bag_dir), '--from-bags']) == 0
    assert str(bag_dir / report.REPORT) in capsys.readouterr().out
    text = (bag_dir / report.REPORT).read_text()
    assert 'rosbags' in text and 'agree with the table' in text
    for name in report.FIGURES.values():
        check_png(bag_dir / name)
    summary = load_summary(run_dir)
    assert_table_equals(text, {e['iteration']: e for e in summary['iterations']})


def test_bags_used_when_there_are_no_series(bag_dir, tmp_path):
    """
    Without series/ the bags are read by default; summary.json is not needed.
    """
    target = tmp_path / 'only_bags'
    target.mkdir()
    shutil.copytree(bag_dir / BAGS_DIR, target / BAGS_DIR)
    run = report.load_run(target)
    assert run.source == 'bags' and run.iterations == list(range(1, TRIALS + 1))
    assert report_cli.main([str(target)]) == 0
    assert 'status: unknown' in (target / report.REPORT).read_text()


def test_bags_of_unfinished_trials_are_ignored(bag_dir, tmp_path):
    """
    With summary.json only its iterations count: a later bag, even half-written, is unread.
    """
    target = tmp_path / 'later'
    shutil.copytree(bag_dir, target)
    shutil.copytree(target / BAGS_DIR / bag_name(3), target / BAGS_DIR / bag_name(4))
    (target / BAGS_DIR / f'{bag_name(5)}.partial').mkdir()
    run = report.load_run(target, from_bags=True)
    assert run.iterations == list(range(1, TRIALS + 1))


def error_of(capsys, argv) -> str:
    """
    Run gantry-report, check it exits 2, and return its error message.
    """
    assert report_cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith('gantry-report: ')
    return err


def test_errors(run_dir, bag_dir, tmp_path, capsys):
    """
    A missing, empty or incomplete folder is refused with a clear message and status 2.
    """
    assert 'no such folder' in error_of(capsys, [str(tmp_path / 'absent')])
    empty = tmp_path / 'empty'
    empty.mkdir()
    assert 'no summary.json' in error_of(capsys, [str(empty)])
    assert 'has no rosbags' in error_of(capsys, [str(run_dir), '--from-bags'])

    broken = tmp_path / 'broken'
    shutil.copytree(run_dir, broken)
    (broken / SERIES_DIR / series_file_name(2)).unlink()
    message = error_of(capsys, [str(broken)])
    assert f'{series_file_name(2)}: missing' in message and 'incomplete' in message

    (broken / SUMMARY).write_text('{"iterations": [')
    assert 'cannot read it' in error_of(capsys, [str(broken)])

    partial = tmp_path / 'partial'
    shutil.copytree(bag_dir, partial)
    (partial / BAGS_DIR / bag_name(3)).rename(partial / BAGS_DIR / f'{bag_name(3)}.partial')
    assert 'incomplete bag' in error_of(capsys, [str(partial), '--from-bags'])

    short = tmp_path / 'short'
    shutil.copytree(bag_dir, short)
    shutil.rmtree(short / BAGS_DIR / bag_name(3))
    assert 'incomplete' in error_of(capsys, [str(short), '--from-bags'])


def test_report_is_regenerated(run_dir, reported):
    """
    A second call rewrites the report files in place and leaves no temporary files.
    """
    assert report.write_report(run_dir) == reported
    assert not [p for p in run_dir.iterdir() if p.name.endswith('.tmp')]
    assert re.search(r'^\| 3 \| ', reported.read_text(), re.MULTILINE)


def test_fig4_and_fig5_detail_show_iteration_6_when_the_run_has_it(tmp_path):
    """
    As in the paper: Fig. 4 and the bottom row of Fig. 5 are iteration 6, and say so.
    """
    out = tmp_path / 'eight'
    assert experiment_main(['--backend', 'offline', '--trials', '8', '--out', str(out),
                            '--quiet', '--set', f'samples_per_trial:={SAMPLES}', '--set',
                            'timing.allow_short_trial:=true']) == 0
    run = report.load_run(out)
    assert run.last == 8 and run.detail == 6
    figures = report.make_figures(run)
    assert 'iteration 6' in figures['trajectory']._suptitle.get_text()
    bottom = [ax.get_title() for ax in figures['tracking'].axes
              if ax.get_title().startswith('Tracking error in iteration')]
    assert bottom == ['Tracking error in iteration 6 (X-axis)',
                      'Tracking error in iteration 6 (Y-axis)']
    assert 'Fig. 4 - Trajectory error in iteration 6' in report.report_markdown(run)


def test_a_run_shorter_than_6_details_its_last_iteration(run_dir):
    """
    Without an iteration 6, Fig. 4 and Fig. 5's bottom row show the last one.
    """
    run = report.load_run(run_dir)
    assert run.detail == run.last == TRIALS


def test_a_wall_clock_run_adds_its_latency_figure_and_table(run_dir, reported, tmp_path):
    """Wall-clock figures in the summary: one more figure and a table of them, in ms."""
    import json
    import shutil
    from gantry_common.wall_figures import WallClockFigures, summary_fields
    assert 'fig_wall_latency' not in reported.read_text()  # a lock-step run has neither
    folder = tmp_path / 'wall'
    shutil.copytree(run_dir, folder)
    summary = load_summary(folder)
    for n, entry in enumerate(summary['iterations']):
        entry.update(summary_fields(WallClockFigures(
            mode='wall', overruns=(n, 0, 2 * n), longest_miss_run=n, latency_p50=1.5e-4,
            latency_p99=8.25e-4 + n * 1e-4, latency_max=3e-3, period_mean=1e-3,
            period_std=2e-5, period_worst=1.75e-3, samples=SAMPLES, latency_bin_width=5e-5,
            latency_histogram=(0, 10 * (n + 1), 40, 7, 0, 1)), {'y': tuple(range(n))}))
    (folder / SUMMARY).write_text(json.dumps(summary))
    text = report.write_report(folder).read_text()
    check_png(folder / 'fig_wall_latency.png')
    assert '](fig_wall_latency.png)' in text and '## Wall clock per iteration' in text
    rows = [line for line in text.split('## Wall clock per iteration')[1].splitlines()
            if line.startswith('| ')]
    assert rows[0].startswith('| Iteration | overruns x1 | overruns x2 | overruns y | '
                              'skipped x1 | skipped x2 | skipped y |')
    assert rows[1] == ('| 1 | 0 | 0 | 0 | 0 | 0 | 0 | 0 | 0.150 | 0.825 | 3.000 | 1.000 | '
                       '0.020 | 1.750 |')
    assert rows[2].startswith('| 2 | 1 | 0 | 2 | 0 | 0 | 1 | 1 | 0.150 | 0.925 |')
    assert len(rows) == 1 + TRIALS  # the header, then one row per iteration


def test_a_learning_run_records_its_convergence_condition_and_the_report_plots_it(tmp_path):
    """A PD-ILC run writes its checks (design and plant) before it starts; the report draws
    them; a GIST run writes none; a damaged record is refused, naming its file."""
    from ilc_core import convergence
    from ilc_core.results import CHECKS_FILE
    from ilc_core.scenario_file import load_scenario
    overrides = ['controller.law:=pid_ilc', f'samples_per_trial:={SAMPLES}',
                 'timing.allow_short_trial:=true']
    out = tmp_path / 'pid_ilc'
    args = [a for o in overrides for a in ('--set', o)]
    assert experiment_main(['--backend', 'offline', '--trials', '2', '--out', str(out),
                            '--quiet', *args]) == 0
    written = json.loads((out / CHECKS_FILE).read_text())
    expected = [convergence.check_record(c)
                for c in convergence.checks(load_scenario(None, overrides))]
    assert [e['source'] for e in written] == ['design', 'plant']
    assert written == json.loads(json.dumps(expected))
    text = report.write_report(out).read_text()
    check_png(out / 'fig_learning_condition.png')
    assert '](fig_learning_condition.png)' in text and '|Q (1 - L PS)|' in text
    gist = tmp_path / 'gist'
    assert experiment_main(['--backend', 'offline', '--trials', '1', '--out', str(gist),
                            '--quiet', *args[2:]]) == 0
    assert not (gist / CHECKS_FILE).exists()
    (out / CHECKS_FILE).write_text(json.dumps([{**written[0], 'magnitude': [[1.0]]}]))
    with pytest.raises(report.ReportError, match=CHECKS_FILE):
        report.write_report(out)
