"""
A law from another package: the example plugin of ``examples/gantry_law_example``.

The module builds that package with colcon into a temporary install (as a user would
build their own package beside ours), puts it on PYTHONPATH, and runs its law offline
and on the five-process graph through the installed ``gantry-experiment``: the entry
point ``gantry.laws: pd_learn`` is found without any change to our packages, and the two
layouts agree bit for bit.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from graph_harness import deadline, run_deadline
from ilc_core import results

pytestmark = pytest.mark.graph

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / 'examples' / 'gantry_law_example'
TRIALS = 3
LAW = ['controller.law:=pd_learn', 'pd_learn.kp:=2000.0', 'pd_learn.kd:=20.0',
       'pd_learn.gamma:=1000.0', 'pd_learn.u_max:=10.0', 'samples_per_trial:=300',
       'timing.allow_short_trial:=true']
BUILD_WALL = 30.0
"""colcon build of the example here, s (a deadline times the slowdown)."""


@pytest.fixture(scope='module')
def plugin_env(tmp_path_factory) -> dict[str, str]:
    """Build the example package; return an environment that has it on the path."""
    base = tmp_path_factory.mktemp('plugin')
    bin_dir = Path(sys.executable).parent
    env = dict(os.environ, PATH=f'{bin_dir}{os.pathsep}{os.environ["PATH"]}')
    done = subprocess.run(
        [sys.executable, '-m', 'colcon', '--log-base', str(base / 'log'), 'build',
         '--base-paths', str(EXAMPLE), '--build-base', str(base / 'build'),
         '--install-base', str(base / 'install')],
        cwd=base, env=env, capture_output=True, text=True, timeout=deadline(BUILD_WALL))
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    site = next((base / 'install').glob('gantry_law_example/lib/python*/site-packages'))
    env['PYTHONPATH'] = os.pathsep.join(p for p in (str(site), env.get('PYTHONPATH')) if p)
    return env


def experiment(env: dict[str, str], out: Path, *args: str,
               overrides: list[str] = LAW) -> subprocess.CompletedProcess:
    """Run the installed gantry-experiment with the law's overrides."""
    command = [str(Path(sys.prefix) / 'bin' / 'gantry-experiment'), '--out', str(out),
               '--trials', str(TRIALS), '--quiet', *args]
    for override in overrides:
        command += ['--set', override]
    return subprocess.run(command, env=env, capture_output=True, text=True,
                          timeout=run_deadline(TRIALS))


def iterations(folder: Path) -> list[dict]:
    """Return a complete run's iterations."""
    summary = results.load_summary(folder)
    assert summary['status'] == 'complete', summary.get('reason')
    assert summary['config']['controller']['law'] == 'pd_learn'
    assert summary['config']['pd_learn']['gamma'] == 1000.0
    return summary['iterations']


def test_plugin_law_runs_offline_and_on_the_graph_alike(plugin_env, tmp_path, domain_id):
    """The plugin's law and its learning give the same numbers in both layouts."""
    offline = tmp_path / 'offline'
    done = experiment(plugin_env, offline, '--backend', 'offline')
    assert done.returncode == 0, done.stderr[-3000:]
    graph = tmp_path / 'graph'
    done = experiment(plugin_env, graph, '--backend', 'graph', '--layout', 'processes',
                      '--domain-id', str(domain_id), '--bag-storage', 'none')
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    assert iterations(graph) == iterations(offline)
    rmse = [it['rmse'] for it in iterations(offline)]
    assert rmse[2] < 0.5 * rmse[0]  # its P-type learning acts: the error falls
    for name in sorted(p.name for p in (offline / results.MEMORY_DIR).iterdir()):
        assert (graph / results.MEMORY_DIR / name).read_bytes() == \
            (offline / results.MEMORY_DIR / name).read_bytes()


def test_without_the_plugin_the_law_is_unknown(tmp_path):
    """Our install alone does not know pd_learn, and says which laws it knows."""
    done = experiment(dict(os.environ), tmp_path / 'run', '--backend', 'offline',
                      overrides=LAW[:1])
    assert done.returncode == 2
    assert "controller.law = 'pd_learn': unknown law; known: gist, st, gst, pid, pid_ilc, noilc" \
        in done.stderr
