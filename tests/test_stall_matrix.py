"""
The stall matrix: every node, stall lengths around the lease and the deadlines, with and
without respawn, on both clocks. Each cell is one graph run (see :mod:`stall_cells`).

The lengths, 1, 4, 6, 8, 12 and 30 s, lie around the graph's deadlines: the plant's command
timeout (0.5 s) and the manager's ``plant_timeout`` (1 s) are passed by all of them, the DDS
lease (5 s) by 6 s and more, the reset deadline ``service_timeout`` (10 s) by 12 and 30 s,
and ``recovery_timeout`` (30 s) by the longest with what its recovery adds.

These runs take about half an hour together, so ``make test`` leaves them out (marker
``stall_matrix``; it keeps the lease-window cell of tests/test_stall_window.py) and
``bench/fault_loop.py`` runs them.
"""

from __future__ import annotations

import pytest

from stall_cells import StallCell, run_cell

SHORT = (1.0, 4.0, 6.0, 8.0)
"""Shorter than the reset deadline: always recovered, with or without respawn."""
CELLS = [StallCell(node, lengths, respawn, clock)
         for clock in ('lockstep', 'wall')
         for node in ('plant', 'controller', 'composed')
         for respawn, runs in ((False, (SHORT, 12.0, 30.0)), (True, (SHORT, (12.0, 30.0))))
         for lengths in runs]


def test_the_matrix_covers_every_node_length_respawn_and_clock():
    """Every (node, length, respawn, clock) of the issue is in some cell."""
    covered = {(c.node, s, c.respawn, c.clock) for c in CELLS for s in c.stalls}
    assert covered == {(n, s, r, k) for n in ('plant', 'controller', 'composed')
                       for s in (*SHORT, 12.0, 30.0) for r in (False, True)
                       for k in ('lockstep', 'wall')}


@pytest.mark.graph
@pytest.mark.stall_matrix
@pytest.mark.parametrize('cell', CELLS, ids=str)
def test_a_stalled_node_comes_back_or_the_run_names_it(cell, ros, domain_id, tmp_path,
                                                       tmp_path_factory):
    """The cell ends with the uninterrupted numbers, or, where allowed, the true reason."""
    run_cell(cell, ros, tmp_path, tmp_path_factory, domain_id)
