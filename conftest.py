"""Fixtures for every test folder of the repository (tests/ and each package's test/)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Callable, Iterable

import numpy as np
import pytest

PLAIN_TIMEOUT = 600.0
"""s for a kernel test file's plain-Python run (the arrays of a few thousand samples)."""


@pytest.fixture
def plain_python(tmp_path: Path) -> Callable[[str, Iterable[str]], dict[str, np.ndarray]]:
    """
    Return ``run(script, keys)``: the arrays a kernel test file saves under ``GANTRY_JIT=0``.

    The script, run as ``python script OUT.npz``, saves its arrays and ``'jit enabled'``;
    ``run`` checks that the kernels really ran as plain Python and that exactly ``keys``
    came back, and returns them (the compiled side is computed in the test's own process).
    """
    def run(script: str, keys: Iterable[str]) -> dict[str, np.ndarray]:
        path = tmp_path / 'plain.npz'
        done = subprocess.run([sys.executable, script, str(path)], capture_output=True,
                              text=True, env=dict(os.environ, GANTRY_JIT='0'),
                              timeout=PLAIN_TIMEOUT)
        assert done.returncode == 0, done.stderr
        with np.load(path) as plain:
            assert not plain['jit enabled']
            assert sorted(plain.files) == sorted([*keys, 'jit enabled'])
            return {key: plain[key] for key in keys}
    return run


@pytest.fixture(autouse=True)
def collector_restored():
    """
    After each test, end the trials its sessions and runtimes left open.

    A plant session or controller runtime holds the garbage collector off from its trial's
    start to its end (gantry_common.collector); a test that stops in between must not leave
    the rest of the session without collection.
    """
    yield
    collector = sys.modules.get('gantry_common.collector')
    if collector is not None and collector.TRIALS.in_trial:
        collector.TRIALS.clear()
