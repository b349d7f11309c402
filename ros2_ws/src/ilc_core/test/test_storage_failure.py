"""
A results folder that cannot be written (a full disk, a read-only or vanished folder): the
run stops with the OS error and the path, nothing stored is damaged, and a resume once
the fault is gone continues bit for bit.

The faults are injected (ENOSPC, EROFS, EIO, EACCES raised where the bytes would go);
tests/test_recovery.py fills a real tmpfs on the graph.
"""

import errno
import os

import pytest

from gantry_experiments.cli import experiment as cli
from ilc_core import memory as memory_module
from ilc_core import results
from ilc_core.memory import memory_file_name

SHORT = ['--set', 'samples_per_trial:=200', '--set', 'timing.allow_short_trial:=true']
TRIALS = 3


def offline(out, *extra) -> int:
    """Run the short offline experiment into ``out``; return the exit status."""
    return cli.main(['--backend', 'offline', '--trials', str(TRIALS), '--out', str(out),
                     '--quiet', *SHORT, *extra])


def files_of(root) -> dict[str, bytes]:
    """Return every file under ``root`` by relative path, with its bytes."""
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob('*'))
            if p.is_file()}


@pytest.mark.parametrize('target', ['series', 'memory', 'summary', 'metrics'])
def test_a_write_failure_stops_the_run_and_a_resume_finishes_it_bit_for_bit(
        tmp_path, monkeypatch, capsys, target):
    """
    The first write of trial 2 that fails (series, memory, summary or metrics): the run
    exits 2 naming the OS error and the file, summary.json says failed with that reason,
    trial 1 is stored as before, and --resume gives the uninterrupted run's files.
    """
    reference = tmp_path / 'reference'
    assert offline(reference) == 0
    out = tmp_path / 'run'
    paths = {'series': out / results.SERIES_DIR / results.series_file_name(2),
             'memory': out / results.MEMORY_DIR / memory_file_name(3),
             'summary': out / results.SUMMARY, 'metrics': out / results.METRICS}
    real = results.atomic_write_text
    state = {'trial_2': False}

    def failing(path, text):
        if path.name == results.series_file_name(2):
            state['trial_2'] = True  # trial 2's commit has begun
        if state['trial_2'] and path == paths[target]:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        real(path, text)
    monkeypatch.setattr(results, 'atomic_write_text', failing)
    monkeypatch.setattr(memory_module, 'atomic_write_text', failing)
    assert offline(out) == 2
    stderr = capsys.readouterr().err
    assert f'No space left on device: {paths[target]}' in stderr, stderr
    summary = results.load_summary(out)
    if target == 'summary':  # the failed summary could not say so: the old one stays
        assert summary['status'] == 'running'
        assert 'summary.json still says running' in stderr
    else:
        assert summary['status'] == 'failed'
        assert summary['reason'] == f'No space left on device: {paths[target]}'
    committed = [e['iteration'] for e in summary['iterations']]
    assert committed == ([1, 2] if target == 'metrics' else [1])
    stored = files_of(reference)
    for name in (f'{results.SERIES_DIR}/{results.series_file_name(1)}',
                 f'{results.MEMORY_DIR}/{memory_file_name(2)}'):
        assert (out / name).read_bytes() == stored[name], name
    monkeypatch.undo()
    assert offline(out, '--resume') == 0
    resumed = results.load_summary(out)
    expected = results.load_summary(reference)
    assert resumed['iterations'] == expected['iterations']
    assert resumed['status'] == 'complete'
    mine = files_of(out)
    for name, data in stored.items():
        if name != results.SUMMARY:
            assert mine[name] == data, name
