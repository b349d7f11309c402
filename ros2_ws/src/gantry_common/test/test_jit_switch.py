"""
The GANTRY_JIT switch of gantry_common.jit, and the cache key of a cross-file kernel.

Each check runs in a fresh interpreter, since the switch is read once, at import.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from gantry_common import jit

KERNEL_MODULES = ('gantry_sim.kernels', 'gist_controller.kernels', 'ilc_core.metrics',
                  'ilc_core.trial_kernel')


def python(code: str, env: dict[str, str],
           cwd: Path | None = None) -> subprocess.CompletedProcess:
    """Run code in a fresh interpreter with these environment changes."""
    return subprocess.run([sys.executable, '-c', textwrap.dedent(code)], capture_output=True,
                          text=True, env=dict(os.environ, **env), cwd=cwd, timeout=300)


def test_jit_0_runs_the_kernels_as_plain_python():
    """GANTRY_JIT=0: jit is the identity and numba is never imported."""
    done = python(f'''
        import importlib, sys
        from gantry_common import jit
        modules = [importlib.import_module(name) for name in {KERNEL_MODULES!r}]
        def f(x):
            return x
        assert not jit.ENABLED and jit.jit(f) is f
        assert modules[0].rhs.__module__ == 'gantry_sim.kernels'
        assert not hasattr(modules[0].rhs, 'py_func')
        assert 'numba' not in sys.modules, 'numba was imported'
    ''', {'GANTRY_JIT': '0'})
    assert done.returncode == 0, done.stderr


@pytest.mark.parametrize('value', ['2', 'no', 'false'])
def test_other_values_are_refused(value):
    """Only 0 and 1 (or unset) are accepted, so a typo does not silently pick a mode."""
    done = python('import gantry_common.jit', {'GANTRY_JIT': value})
    assert done.returncode != 0
    assert f'GANTRY_JIT={value!r}: must be 0 (plain Python) or 1 (compiled)' in done.stderr


def test_default_compiles_with_numba():
    """Unset (as here) or 1: the kernels are numba dispatchers, cached, not fastmath."""
    assert jit.ENABLED
    from gantry_sim import kernels
    assert kernels.rhs.py_func.__name__ == 'rhs'
    assert kernels.rhs.targetoptions == {'nopython': True, 'boundscheck': None}  # no fastmath
    assert kernels.rhs.stats.cache_path, 'cache=True gives a cache directory'


def test_no_writable_cache_compiles_per_process_with_one_warning():
    """Where numba can cache nowhere, the kernels still compile (uncached), and it says so."""
    done = python('''
        from gantry_sim import kernels
        assert kernels.quantise(0.7, 0.5) == 0.5
        assert kernels.quantise.stats.cache_path is None
    ''', {'GANTRY_JIT': '1', 'NUMBA_CACHE_LOCATOR_CLASSES': 'IPythonCacheLocator'})
    assert done.returncode == 0, done.stderr
    assert done.stderr.count('RuntimeWarning: numba has no writable cache') == 1, done.stderr


def test_a_cross_file_kernel_recompiles_when_its_callee_changes(tmp_path):
    """With source_digest in its closure, the caller's cache entry follows the callee."""
    (tmp_path / 'callee.py').write_text(textwrap.dedent('''
        from gantry_common.jit import jit

        @jit
        def step(x):
            return x + 1.0
    '''))
    (tmp_path / 'caller.py').write_text(textwrap.dedent('''
        import callee
        from gantry_common.jit import jit, source_digest

        def build(dependencies):
            @jit
            def run(x):
                dependencies
                return callee.step(x) * 10.0
            return run

        run = build(source_digest(callee))
    '''))
    env = {'NUMBA_CACHE_DIR': str(tmp_path / 'cache'), 'GANTRY_JIT': '1',
           'PYTHONPATH': os.pathsep.join([str(tmp_path), os.environ.get('PYTHONPATH', '')])}
    code = 'import caller; print(caller.run(1.0), dict(caller.run.stats.cache_hits))'
    first = python(code, env, tmp_path)
    again = python(code, env, tmp_path)
    assert first.stdout.split()[0] == again.stdout.split()[0] == '20.0', first.stderr
    assert '{}' in first.stdout and '{}' not in again.stdout  # compiled, then from the cache
    (tmp_path / 'callee.py').write_text((tmp_path / 'callee.py').read_text()
                                        .replace('x + 1.0', 'x + 2.0'))
    changed = python(code, env, tmp_path)
    assert changed.stdout.split()[0] == '30.0', changed.stderr + changed.stdout
