"""
The stall matrix's cells: a node stopped (SIGSTOP) for a while in a trial, then continued.

A cell names the node (the plant, controller x2, or the composed controllers' process), the
clock, whether the supervisor restarts stalled nodes (``--respawn``), and one stall length
per trial from trial 2 on (several lengths share one run, the shortest first; a length that
may end the run comes last). What each cell must end with, as docs/faults.md says:

- every stall shorter than the reset deadline (``service_timeout``) is recovered, with or
  without respawn: lock-step gives the numbers of an uninterrupted (offline) run bit for bit,
  the wall clock completes every trial with its figures;
- a longer one is recovered the same way with respawn; without it the run may instead fail
  with the true reason: the stalled node named, with how long it did not answer.
"""

from __future__ import annotations

import math
import re
import signal
import time
from dataclasses import dataclass

from gantry_common import interface as api
from gantry_common.dds import lease_duration
from gantry_experiments.runner.graph import COMPOSED_NODE
from graph_harness import GraphRun, Watcher, assert_same_iterations, option, recovery_wall
from ilc_core import results
from test_recovery import offline_iterations

LEASE = lease_duration()
"""The graph's DDS participant lease [s]."""
WALL = ['sample_time:=0.02', 'samples_per_trial:=75', 'timing.mode:=wall',
        'timing.max_overrun_fraction:=0.2']
"""Wall-clock trials as tests/test_wall.py runs them: 1.5 s at 50 Hz, 20 % misses allowed
from load (a machine under load misses deadlines at 1 kHz; the stall is what is tested)."""
STALL_AT_MS = {'lockstep': 100, 'wall': 200}
"""Where in its trial a node is stopped (simulated ms): early, so that the stall lands in the
trial even when the test's view lags the graph."""
PROCESS = {'plant': api.PLANT_NODE, 'controller': api.controller_node('x2'),
           'composed': COMPOSED_NODE}
SILENT = {'plant': r'the plant', 'controller': r'controller x2',
          'composed': r'controller (x1|x2|y)'}
"""How the manager names each stalled node in the reason a run fails with."""


@dataclass(frozen=True)
class StallCell:
    """One run of the stall matrix (see the module docstring)."""

    node: str
    lengths: tuple[float, ...] | float
    respawn: bool
    clock: str

    @property
    def stalls(self) -> tuple[float, ...]:
        """Return the stall lengths, one per trial from trial 2 on [s]."""
        return self.lengths if isinstance(self.lengths, tuple) else (self.lengths,)

    @property
    def may_fail(self) -> bool:
        """Return True if the docs allow the run to end on its last stall, with a reason."""
        return not self.respawn and self.stalls[-1] >= option('service_timeout')

    @property
    def trials(self) -> int:
        """Return the run's trials: one before the stalls, one each, one spare after."""
        return len(self.stalls) + 2

    def __str__(self) -> str:
        """Return the cell's id, as pytest shows it."""
        lengths = '+'.join(f'{s:g}s' for s in self.stalls)
        return f'{self.node}-{lengths}-{self.clock}-{"respawn" if self.respawn else "alone"}'


def run_cell(cell: StallCell, ros, tmp_path, tmp_path_factory, domain_id: int) -> None:
    """Run one cell and check how it ends (see the module docstring)."""
    assert all(a <= b for a, b in zip(cell.stalls, cell.stalls[1:])), 'shortest first'
    if not cell.respawn:
        assert all(s < option('service_timeout') for s in cell.stalls[:-1]), 'may fail last'
    wall = cell.clock == 'wall'
    overrides = WALL if wall else []
    reference = None if wall else offline_iterations(
        tmp_path_factory, cell.trials, overrides=overrides)
    watcher = Watcher(ros())
    out = tmp_path / 'run'
    # Each stall is waited out, then recovered from: allow for both in the run's deadline.
    recoveries = len(cell.stalls) + math.ceil(sum(cell.stalls) / recovery_wall())
    with GraphRun(out, domain_id, cell.trials, respawn=cell.respawn, overrides=overrides,
                  recoveries=recoveries, composed=cell.node == 'composed') as run:
        trial = 1
        for length in cell.stalls:
            if run.finished_at is not None:
                break
            trial = watcher.wait_for_sample(trial + 1, STALL_AT_MS[cell.clock],
                                            cell.trials - 1)
            run.signal(PROCESS[cell.node], signal.SIGSTOP)
            stopped = time.monotonic()
            try:
                watcher.harness.spin_until(
                    lambda: time.monotonic() - stopped >= length or run.finished_at,
                    length + run.join_deadline(), f'a stall of {length} s')
            finally:
                run.signal(PROCESS[cell.node], signal.SIGCONT)
        status = run.join()
    summary = results.load_summary(out)
    if status != 0:
        reason = run.report.failure
        assert cell.may_fail, f'{cell}: the run failed: {reason}'
        assert re.fullmatch(SILENT[cell.node] + r' did not answer the (reset|start) of trial '
                            r'\d+ attempt \d+ for \d+\.\d s \(stalled or overloaded.*\)',
                            reason), reason
        assert summary['status'] == 'failed' and summary['reason'] == reason
        return
    assert summary['status'] == 'complete', summary.get('reason')
    assert len(summary['iterations']) == cell.trials
    if reference is not None:
        assert_same_iterations(summary['iterations'], reference)
    else:
        for entry in summary['iterations']:
            assert all(math.isfinite(entry[k]) for k in ('rmse', 'maxae'))
