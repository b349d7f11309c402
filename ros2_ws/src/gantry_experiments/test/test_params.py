"""The parameter listing (gantry-params, gantry-experiment --list-params) shows every spec."""

import dataclasses

import pytest

from gantry_common.timing import ClockOptions, Timing
from gantry_experiments import params
from gantry_experiments.cli import experiment, params as params_cli
from gantry_sim.plant import PlantParams
from gantry_sim.reference import ReferenceParams
from gist_controller.laws import BUILT_IN_LAWS, LAW_PARAMETER, law_names
from ilc_core.learning import LearningOptions
from ilc_core.parameters import format_value, learning_laws
from ilc_core.scenario_file import SHARED_BLOCK, default_scenario_path, read_parameter_file

SHARED = ('', 'timing', 'reference', 'plant')


def spec_names(prefix, cls):
    """Return the dotted names of a config dataclass's spec'd fields."""
    return [f'{prefix}.{f.name}' if prefix else f.name for f in dataclasses.fields(cls)
            if 'spec' in f.metadata]


def every_spec_name():
    """Return every dotted name the specs define, walked here independently of the module."""
    names = (spec_names('', Timing) + spec_names('timing', ClockOptions)
             + spec_names('reference', ReferenceParams) + spec_names('plant', PlantParams))
    for law in BUILT_IN_LAWS.values():
        names += spec_names(law.block, law.gains_type)
    return names + spec_names('learning', LearningOptions) + [LAW_PARAMETER]


def test_every_spec_field_is_listed_once():
    """Each field of every spec (and controller.law) is one row, with its unit and text."""
    rows = params.parameter_rows()
    names = [r.name for r in rows]
    assert len(names) == len(set(names))
    assert set(every_spec_name()) <= set(names)
    row = {r.name: r for r in rows}['sample_time']
    assert (row.unit, row.range, row.laws) == ('s', '(0, 1]', 'every law')
    assert row.description.startswith('Sample period Ts')
    text = params.format_text(rows)
    assert all(f'  {name} ' in text for name in names)


def test_defaults_are_the_packaged_files_values():
    """Every default shown is the packaged experiment.yaml's value, as the file writes it."""
    packaged = read_parameter_file(default_scenario_path())[SHARED_BLOCK]
    rows = params.parameter_rows()
    assert {r.name: r.default for r in rows} == {n: format_value(v)
                                                  for n, v in packaged.items()}
    assert {r.name: r.default for r in rows}['plant.coulomb_friction'] == '[5.0, 6.0, 4.0]'


@pytest.mark.parametrize('law', list(BUILT_IN_LAWS))
def test_a_law_filter_shows_its_block_and_the_shared_ones(law):
    """--law NAME: exactly that law's block, the shared blocks, learning only if it learns."""
    rows = params.parameter_rows(law)
    block = BUILT_IN_LAWS[law].block
    expected = [n for n in every_spec_name()
                if n.partition('.')[0] in ('timing', 'reference', 'plant', block)
                or '.' not in n or n == LAW_PARAMETER
                or (n.startswith('learning.') and law in learning_laws())]
    assert sorted(r.name for r in rows) == sorted(set(expected))
    other_blocks = {b.block for b in BUILT_IN_LAWS.values()} - {block}
    assert not [r.name for r in rows if r.name.partition('.')[0] in other_blocks
                and r.name != LAW_PARAMETER]


def test_each_block_is_marked_with_the_laws_that_read_it():
    """Gain blocks: their law; shared blocks and controller.law: every law; learning: learners."""
    readers = {r.name: r.laws for r in params.parameter_rows()}
    assert readers['st.k1'] == 'law st'
    assert readers['controller.k1'] == 'law gist'
    assert readers['noilc.sync_weight'] == 'law noilc'
    assert readers[LAW_PARAMETER] == readers['plant.k_v'] == 'every law'
    assert readers['learning.gain_decay'] == 'the laws that learn: gist, pid_ilc, noilc'


def test_markdown_has_a_heading_per_block_and_a_row_per_parameter():
    """--format markdown: one table row per parameter, one heading per block, deterministic."""
    rows = params.parameter_rows()
    text = params.format_markdown(rows)
    assert text == params.format_markdown(params.parameter_rows())
    table = [line for line in text.splitlines() if line.startswith('| `')]
    assert len(table) == len(rows)
    headings = [line for line in text.splitlines() if line.startswith('## ')]
    assert len(headings) == len({r.block for r in rows}) == 4 + len(law_names()) + 1
    u_max = [line for line in table if line.startswith('| `st.u_max`')][0]
    assert u_max.count(' | ') == 5  # the | of |u| is escaped, not a column
    assert str(default_scenario_path()) not in text  # no path of this machine


def test_gantry_params_and_list_params_print_the_same(capsys):
    """gantry-params and gantry-experiment --list-params are one listing."""
    assert params_cli.main(['--law', 'pid', '--format', 'markdown']) == 0
    tool = capsys.readouterr().out
    assert experiment.main(['--list-params', '--law', 'pid', '--format', 'markdown']) == 0
    assert capsys.readouterr().out == tool
    assert '`pid.bandwidth`' in tool and '`st.k1`' not in tool


def test_an_unknown_law_is_refused(capsys):
    """--law foo names the known laws."""
    assert params_cli.main(['--law', 'foo']) == 2
    assert 'unknown law; known: gist' in capsys.readouterr().err


def test_law_without_list_params_is_refused(capsys, tmp_path):
    """gantry-experiment --law pid would look like choosing the law: it is refused."""
    assert experiment.main(['--law', 'pid', '--out', str(tmp_path / 'r')]) == 2
    assert '--set controller.law:=NAME' in capsys.readouterr().err
    with pytest.raises(SystemExit):
        experiment.main([])  # --out is still required to run


def test_the_listing_fits_99_columns_and_shows_floats_for_reading():
    """Every line of the listing is at most 99 columns; a float shows 12 digits, no artefact."""
    text = params.format_text(params.parameter_rows())
    assert max(len(line) for line in text.splitlines()) <= params.TEXT_WIDTH == 99
    assert format_value(9.669500000000001) == '9.6695'
    assert (format_value(0.001), format_value(1.0), format_value(1500)) == ('0.001', '1.0', '1500')
    assert format_value(1e-9) == '1e-09' and format_value(0.1 + 0.2) == '0.3'
    row = {r.name: r for r in params.parameter_rows()}['pid.model_mass']
    assert row.default == '[9.6695, 9.5275, 11.512]'


TUNED_PID = default_scenario_path().parent / 'tuned' / 'pid.yaml'


def test_gantry_params_layers_files_and_says_where_each_value_is_from(capsys, tmp_path):
    """--config pid.yaml --set ...: the tuned values shown, each marked with its source."""
    assert params_cli.main(['--law', 'pid', '--config', str(TUNED_PID), '--set',
                            'pid.u_max:=8.0']) == 0
    text = capsys.readouterr().out
    tuned = read_parameter_file(TUNED_PID)[SHARED_BLOCK]
    rows = {r.name: r for r in params.parameter_rows('pid', [TUNED_PID], ['pid.u_max:=8.0'])}
    assert rows['pid.bandwidth'].default == format_value(tuned['pid.bandwidth'])
    assert rows['pid.bandwidth'].source == str(TUNED_PID)
    assert rows['pid.u_max'].source == '--set pid.u_max:=8.0'
    assert rows['plant.k_v'].source == 'experiment.yaml (packaged)'
    assert f'value from {TUNED_PID}' in text and 'value from --set pid.u_max:=8.0' in text
    assert text.count('value from') == len(tuned)  # pid.u_max's: --set, not the file
