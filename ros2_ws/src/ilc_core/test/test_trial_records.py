"""
assemble: the trial record from the plant's and the controllers' whole-trial tables.

In lock-step every sample applies its own command; on the wall clock a held sample applies
the one before. Both are checked against tables built by hand, with distinct values per
sample and axis, so that a command taken from the wrong sample shows.
"""

import numpy as np
import pytest

from gantry_common import interface as api
from gantry_common.attempt import AttemptId
from gantry_common.records import RecordTable
from gantry_common.timing import Timing
from ilc_core.trial_records import applied_samples, assemble, fill_skipped

N = 8
TIMING = Timing(sample_time=0.001, samples_per_trial=N)
ATTEMPT = AttemptId(2, 1)
U_ST, U_ILC, U = (api.DIAGNOSTIC_FIELDS.index(name) for name in ('u_st', 'u_ilc', 'u'))


def controller_outputs(j: int) -> np.ndarray:
    """Return axis j's law outputs (N, 7): every value different, u = u_st + u_ilc."""
    out = np.array([[(j + 1) * 10.0 + k + f / 10.0 for f in range(len(api.DIAGNOSTIC_FIELDS))]
                    for k in range(N)])
    out[:, U] = out[:, U_ST] + out[:, U_ILC]
    return out


def tables(applied: list[np.ndarray]) -> tuple[RecordTable, dict[str, RecordTable], tuple]:
    """Return plant and controller tables of one trial; the plant applied ``applied[j]``."""
    r, r_dot = np.linspace(0.0, 0.01, N), np.linspace(0.1, 0.2, N)
    pos = np.array([[0.001 * k + j for j in range(3)] for k in range(N)])
    vel = pos * 2.0
    keys = np.column_stack([np.full(N, ATTEMPT.trial), np.full(N, ATTEMPT.attempt),
                            np.arange(N)]).astype(float)
    plant = RecordTable(api.PLANT_RECORD_FIELDS, np.column_stack(
        [keys, pos, vel, np.zeros((N, 3)), np.column_stack(applied)]))
    controllers = {axis: RecordTable(api.CONTROLLER_RECORD_FIELDS, np.column_stack(
        [keys, pos[:, j], vel[:, j], r, r_dot, controller_outputs(j)]))
        for j, axis in enumerate(api.AXES)}
    return plant, controllers, (r, r_dot)


def applied_commands(sources: dict[str, np.ndarray]) -> list[np.ndarray]:
    """Return the currents the plant applied per axis: u of each sample's source, 0 before."""
    applied = []
    for j, axis in enumerate(api.AXES):
        u = controller_outputs(j)[:, U]
        applied.append(np.where(sources[axis] >= 0, u[np.maximum(sources[axis], 0)], 0.0))
    return applied


def test_applied_samples_follow_the_holds_back():
    assert applied_samples((), 5).tolist() == [0, 1, 2, 3, 4]
    assert applied_samples((2, 3), 5).tolist() == [0, 1, 1, 1, 4]
    assert applied_samples((0, 1, 4), 5).tolist() == [-1, -1, 2, 3, 3]


def test_lockstep_records_assemble_into_the_controllers_outputs():
    plant, controllers, (r, r_dot) = tables([controller_outputs(j)[:, U] for j in range(3)])
    recorder, problems = assemble(ATTEMPT, TIMING, r, r_dot, plant, controllers)
    assert problems == []
    record = recorder.finish()
    for j in range(3):
        assert np.array_equal(record.diagnostics[:, j, :], controller_outputs(j))


def test_held_samples_apply_and_learn_from_the_command_before():
    held = {'x1': (0, 3, 4), 'x2': (), 'y': (7,)}
    sources = {axis: applied_samples(held[axis], N) for axis in api.AXES}
    applied = applied_commands(sources)
    plant, controllers, (r, r_dot) = tables(applied)
    # Read as lock-step, the held samples are a mismatch, named with their sample.
    _, problems = assemble(ATTEMPT, TIMING, r, r_dot, plant, controllers)
    assert problems[0].startswith('controller x1: u at sample 0 is ')
    recorder, problems = assemble(ATTEMPT, TIMING, r, r_dot, plant, controllers, held)
    assert problems == []
    record = recorder.finish()
    for j, axis in enumerate(api.AXES):
        mine, source = controller_outputs(j), sources[axis]
        got = record.diagnostics[:, j, :]
        # s, phi, rho, v: as computed at each sample; u_st, u_ilc, u: those applied.
        assert np.array_equal(got[:, :U_ST], mine[:, :U_ST])
        for k in range(N):
            expected = mine[source[k], U_ST:] if source[k] >= 0 else np.zeros(3)
            assert np.array_equal(got[k, U_ST:], expected), (axis, k)
    # What learning stores: x1's u_ilc at 3 and 4 is sample 2's, and zero before sample 1.
    u_ilc = record.diagnostic('u_ilc')[:, 0]
    assert u_ilc[0] == 0.0 and u_ilc[3] == u_ilc[4] == controller_outputs(0)[2, U_ILC]


def test_a_held_sample_the_plant_did_not_hold_is_a_problem():
    held = {'x1': (5,), 'x2': (), 'y': ()}
    applied = [controller_outputs(j)[:, U].copy() for j in range(3)]
    applied[0][5] = applied[0][4]
    applied[0][6] = 99.0  # the plant applied something no controller sent
    plant, controllers, (r, r_dot) = tables(applied)
    _, problems = assemble(ATTEMPT, TIMING, r, r_dot, plant, controllers, held)
    assert problems and problems[0] == (
        f'controller x1: u at sample 6 is {float(controller_outputs(0)[6, U])!r}, the plant has '
        '99.0')
    held = {'x1': (4, 5), 'x2': (), 'y': ()}  # a hold the plant did not make
    _, problems = assemble(ATTEMPT, TIMING, r, r_dot, plant, controllers, held)
    assert problems and 'u at sample 4 is' in problems[0] \
        and '(held from sample 3)' in problems[0]


def test_a_measurement_other_than_the_plants_is_listed_first():
    """
    A complete record that contradicts the plant's is unfit; the conflicts come first.

    x2 measured another position at sample 3 than the plant published (a conflict between
    the tables, not in what the recorder holds); the plant applied 99 A to y at sample 6,
    which the tables' check and the recorder's each report, in that order.
    """
    applied = [controller_outputs(j)[:, U].copy() for j in range(3)]
    applied[2][6] = 99.0
    plant, controllers, (r, r_dot) = tables(applied)
    data = controllers['x2'].data.copy()
    data[3, api.CONTROLLER_RECORD_FIELDS.index('position')] = 0.5
    controllers['x2'] = RecordTable(api.CONTROLLER_RECORD_FIELDS, data)
    recorder, problems = assemble(ATTEMPT, TIMING, r, r_dot, plant, controllers)
    assert recorder.missing() == 0
    (own,) = recorder.problems()
    assert own.startswith('command of y at sample 6 is 99.0, its controller sent u = ')
    assert problems == [f'controller x2: position at sample 3 is 0.5, the plant has '
                        f'{float(plant.column("pos_x2")[3])!r}',
                        f'controller y: u at sample 6 is {float(controller_outputs(2)[6, U])!r}'
                        ', the plant has 99.0', own]

@pytest.mark.parametrize('held', [{'x1': (1,)}, {'y': (0, 1, 2)}])
def test_holds_never_change_the_measured_or_reference_columns(held):
    plant, controllers, (r, r_dot) = tables([controller_outputs(j)[:, U] for j in range(3)])
    recorder, _ = assemble(ATTEMPT, TIMING, r, r_dot, plant, controllers, held)
    record = recorder.finish()
    assert np.array_equal(record.position, plant.block('pos_x1', 3))
    assert np.array_equal(record.reference, r)


def skipping(controllers: dict[str, RecordTable], axis: str, rows: tuple) -> dict:
    """Return the tables with ``rows`` of ``axis`` emptied (NaN), as a skipping controller's."""
    data = controllers[axis].data.copy()
    data[list(rows), 3:] = np.nan
    return {**controllers, axis: RecordTable(api.CONTROLLER_RECORD_FIELDS, data)}


def test_skipped_samples_take_what_the_plant_published_and_applied():
    """A skipped row: the plant's measurement, the reference, all outputs of the applied one."""
    held = {'x1': (0, 3, 4, 5), 'x2': (), 'y': (6,)}
    skipped = {'x1': (0, 4), 'x2': (), 'y': (6,)}
    sources = {axis: applied_samples(held[axis], N) for axis in api.AXES}
    applied = applied_commands(sources)
    plant, complete, (r, r_dot) = tables(applied)
    sent = skipping(skipping(complete, 'x1', skipped['x1']), 'y', skipped['y'])
    filled, problems = fill_skipped(plant, sent, r, r_dot, held, skipped)
    assert problems == []
    assert filled['x2'] is sent['x2']  # nothing skipped: the table itself
    for j, axis in enumerate(api.AXES):
        mine = controller_outputs(j)
        for k in skipped[axis]:
            row = dict(zip(api.CONTROLLER_RECORD_FIELDS, filled[axis].data[k]))
            assert (row['position'], row['velocity']) == (plant.column(f'pos_{axis}')[k],
                                                          plant.column(f'vel_{axis}')[k])
            assert (row['r'], row['r_dot']) == (r[k], r_dot[k])
            source = sources[axis][k]
            outputs = [row[name] for name in api.DIAGNOSTIC_FIELDS]
            assert outputs == (mine[source].tolist() if source >= 0 else [0.0] * 7), (axis, k)
        others = [k for k in range(N) if k not in skipped[axis]]
        assert np.array_equal(filled[axis].data[others], complete[axis].data[others])
    recorder, problems = assemble(ATTEMPT, TIMING, r, r_dot, plant, filled, held)
    assert problems == []
    record = recorder.finish()
    assert record.diagnostic('u')[4, 0] == controller_outputs(0)[2, U]  # held from sample 2


def test_a_skipped_sample_must_be_held_and_empty():
    held = {'x1': (3,), 'x2': (), 'y': ()}
    applied = [controller_outputs(j)[:, U].copy() for j in range(3)]
    applied[0][3] = applied[0][2]
    plant, complete, (r, r_dot) = tables(applied)
    _, problems = fill_skipped(plant, skipping(complete, 'x1', (3, 5)), r, r_dot, held,
                               {'x1': (3, 5)})
    assert problems == ['controller x1: sample 5 is skipped, yet the plant applied a command '
                        'of it']
    _, problems = fill_skipped(plant, complete, r, r_dot, held, {'x1': (3,)})
    assert problems == ['controller x1: a skipped sample has values in its record']
    # Unfilled, the empty row is refused as non-finite.
    _, problems = assemble(ATTEMPT, TIMING, r, r_dot, plant, skipping(complete, 'x1', (3,)),
                           held)
    assert problems and 'non-finite position at sample 3' in problems[0]
