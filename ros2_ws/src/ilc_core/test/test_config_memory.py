"""
Unit tests of the scenario loader and of the persisted learning memory.
"""

import hashlib
import json
import math

import numpy as np
import pytest
import yaml

from gantry_common.spec import ConfigError
from gist_controller.memory import encode_memory
from ilc_core.scenario import Scenario
from ilc_core.scenario_file import (PACKAGED_SOURCE, SHARED_BLOCK, default_scenario_path,
                                    load_scenario, parse_override, read_parameter_file,
                                    scenario_sources, user_settings)
from ilc_core.memory import (
    atomic_write_text, InvalidMemory, LearningMemory, load_memory, memory_file_name,
    save_memory)


def test_defaults_are_the_papers():
    """
    The packaged scenario holds Table I and the gains of Section IV.
    """
    scenario = load_scenario()
    p = scenario.plant
    table_i = {'m_e': 11.512, 'm_c': 4.371, 'm_1': 1.728, 'm_2': 1.586, 'k_v': 8693.7,
               'gamma_1': 172.7, 'gamma_2': 172.7, 'gamma_e': 172.7, 'k_f': 100.0}
    for name, value in table_i.items():
        assert getattr(p, name) == value, name
    assert p.mass_x1 == pytest.approx((11.512 + 4.371) / 2.0 + 1.728, rel=1e-15)
    assert p.mass_x2 == pytest.approx((11.512 + 4.371) / 2.0 + 1.586, rel=1e-15)
    assert p.flexure_sign == 'restoring'
    c = scenario.law_gains
    paper_gains = {'k1': 0.1, 'k2': 0.1, 'kc': 0.1, 'q': 1.5, 'beta': 0.1, 'lam': 5.0}
    for name, value in paper_gains.items():
        assert getattr(c, name) == value, name
    # The learning is only meaningful with the non-repeating force and sensor noise off.
    assert p.random_force_std == 0.0
    assert p.encoder_resolution == 0.0


def test_default_path_is_the_scenario_file():
    """
    The default scenario path points at an existing experiment.yaml.
    """
    path = default_scenario_path()
    assert path.name == 'experiment.yaml' and path.is_file()
    assert load_scenario(path) == load_scenario()


def test_overrides_apply():
    """
    name:=value overrides replace scenario values (read as YAML; name=value is refused).
    """
    scenario = load_scenario(overrides=['controller.q:=1.0', 'plant.k_v:=4000',
                                        'samples_per_trial:=200', 'timing.allow_short_trial:=true',
                                        'plant.flexure_sign:=literal'])
    assert scenario.law_gains.q == 1.0
    assert scenario.plant.k_v == 4000.0 and isinstance(scenario.plant.k_v, float)
    assert scenario.timing.samples_per_trial == 200
    assert scenario.plant.flexure_sign == 'literal'
    default = load_scenario()
    assert scenario.law_gains.k1 == default.law_gains.k1
    # A different learning configuration has a different fingerprint.
    assert scenario.learning_fingerprint() != default.learning_fingerprint()


def test_the_clock_mode_is_a_scenario_option_outside_the_memory_fingerprint():
    """timing.mode is lock-step by default, wall on request; a memory serves either."""
    default = load_scenario()
    assert default.clock.mode == 'lockstep' and not default.clock.wall
    wall = load_scenario(overrides=['timing.mode:=wall', 'timing.max_overrun_fraction:=0.1'])
    assert wall.clock.wall and wall.clock.max_overrun_fraction == 0.1
    assert wall.to_dict()['timing'] == {'mode': 'wall', 'max_overrun_fraction': 0.1,
                                        'allow_short_trial': False, 'realtime': False,
                                        'realtime_priority': 50, 'realtime_cpus': 'all'}
    assert default.to_dict()['timing']['mode'] == 'lockstep'
    assert wall.learning_fingerprint() == default.learning_fingerprint()
    with pytest.raises(ConfigError, match="timing.mode = 'free': must be one of lockstep, wall"):
        load_scenario(overrides=['timing.mode:=free'])
    with pytest.raises(ConfigError, match='timing.max_overrun_fraction'):
        load_scenario(overrides=['timing.max_overrun_fraction:=1.5'])


def test_the_realtime_option_is_checked_and_outside_the_memory_fingerprint():
    """timing.realtime* from the file and --set: ranges and CPU lists checked by name."""
    default = load_scenario()
    assert (default.clock.realtime, default.clock.realtime_priority,
            default.clock.realtime_cpus) == (False, 50, 'all')
    rt = load_scenario(overrides=['timing.mode:=wall', 'timing.realtime:=true',
                                  'timing.realtime_priority:=70', "timing.realtime_cpus:='1'"])
    assert rt.clock.realtime_request.priority == 70
    assert rt.clock.realtime_request.cpus == frozenset({1})
    assert rt.learning_fingerprint() == default.learning_fingerprint()
    for value in (0, 100):
        with pytest.raises(ConfigError, match=f'timing.realtime_priority = {value}: must be'):
            load_scenario(overrides=[f'timing.realtime_priority:={value}'])
    with pytest.raises(ConfigError, match='timing.realtime_cpus = 1: write the CPUs as a '
                       'string'):
        load_scenario(overrides=['timing.realtime_cpus:=1'])
    with pytest.raises(ConfigError, match="timing.realtime_cpus = '0-x'"):
        load_scenario(overrides=['timing.realtime_cpus:=0-x'])
    with pytest.raises(ConfigError, match='timing.realtime: expected true or false'):
        load_scenario(overrides=['timing.realtime:=yes please'])


@pytest.mark.parametrize('override, needle', [
    ('controller.bogus:=1', 'controller.bogus'),
    ('plant.m_1:=-2.0', 'plant.m_1'),
    ('controller.lam:=0', 'controller.lam'),
    ('plant.coulomb_friction:=[1.0, 2.0]', 'plant.coulomb_friction'),
    ('sample_time:=1.0000000001e-3', 'sample_time'),
    ('controller.q', 'controller.q'),
    (':=3', 'empty parameter name'),
    ('controller.q:=[1, 2', 'controller.q'),
])
def test_bad_override(override, needle):
    """
    An unknown, invalid or malformed override raises ConfigError naming it.
    """
    with pytest.raises(ConfigError) as info:
        load_scenario(overrides=[override])
    assert needle in str(info.value)


def write_scenario(tmp_path, edit):
    """
    Write a copy of the packaged scenario with ``edit(params)`` applied; return its path.
    """
    tree = yaml.safe_load(default_scenario_path().read_text())
    edit(tree[SHARED_BLOCK]['ros__parameters'])
    path = tmp_path / 'scenario.yaml'
    path.write_text(yaml.safe_dump(tree))
    return path


def test_copy_of_scenario_loads(tmp_path):
    """
    An unedited copy loads to the same scenario (so the edits below are the only cause).
    """
    path = write_scenario(tmp_path, lambda params: None)
    assert load_scenario(path) == load_scenario()


def test_unknown_key_in_yaml(tmp_path):
    """
    An unknown parameter in the file is an error naming it and the file.
    """
    path = write_scenario(tmp_path, lambda params: params['plant'].update(k_z=1.0))
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    assert 'plant.k_z' in str(info.value)
    assert str(path) in str(info.value)


def test_unknown_group_in_yaml(tmp_path):
    """
    An unknown group of parameters is an error naming the dotted name.
    """
    path = write_scenario(tmp_path, lambda params: params.update(extras={'gain': 2.0}))
    with pytest.raises(ConfigError, match=r'extras\.gain'):
        load_scenario(path)


def test_a_file_layers_on_the_packaged_one(tmp_path):
    """
    A --config file need not hold every value: the packaged file gives the rest, a later
    file wins over an earlier one, --set over both; the sources say which gave each value.
    """
    path = write_scenario(tmp_path, lambda params: params['controller'].pop('epsilon'))
    assert load_scenario(path) == load_scenario()
    first, second = tmp_path / 'first.yaml', tmp_path / 'second.yaml'
    first.write_text('/**:\n  ros__parameters:\n    plant:\n      k_v: 4000.0\n'
                     '      m_e: 12.0\n')
    second.write_text('/**:\n  ros__parameters:\n    plant:\n      k_v: 5000.0\n')
    scenario = load_scenario([first, second], ['plant.m_e:=13.0'])
    assert (scenario.plant.k_v, scenario.plant.m_e) == (5000.0, 13.0)
    assert load_scenario([second, first]).plant.k_v == 4000.0
    sources = scenario_sources([first, second], ['plant.m_e:=13.0'])
    assert sources['plant.k_v'] == str(second)
    assert sources['plant.m_e'] == '--set plant.m_e:=13.0'
    assert sources['plant.m_c'] == PACKAGED_SOURCE
    assert user_settings([first, second], []) == {'plant.k_v': str(second),
                                                  'plant.m_e': str(first)}


def test_a_missing_key_is_an_error_naming_it():
    """
    Without the packaged file beneath, a missing parameter is an error naming it.
    """
    values = read_parameter_file(default_scenario_path())[SHARED_BLOCK]
    del values['controller.epsilon']
    with pytest.raises(ConfigError) as info:
        Scenario.from_parameters(values)
    assert 'missing' in str(info.value)
    assert 'controller.epsilon' in str(info.value)


def test_a_bad_value_in_a_later_layer_names_that_file(tmp_path):
    """The first file whose layer fails is named, not the packaged one or an earlier file."""
    good, bad = tmp_path / 'good.yaml', tmp_path / 'bad.yaml'
    good.write_text('/**:\n  ros__parameters:\n    plant:\n      k_v: 4000.0\n')
    bad.write_text('/**:\n  ros__parameters:\n    plant:\n      m_e: -1.0\n')
    with pytest.raises(ConfigError, match=f'^{bad}: plant.m_e = -1.0: must be'):
        load_scenario([good, bad])


def test_bad_yaml_file(tmp_path):
    """
    A file that is not valid YAML, not a mapping, or absent is an error naming the file.
    """
    broken = tmp_path / 'broken.yaml'
    broken.write_text('/**:\n  ros__parameters: [1, 2\n')
    with pytest.raises(ConfigError, match='broken.yaml'):
        load_scenario(broken)
    listing = tmp_path / 'list.yaml'
    listing.write_text('- 1\n- 2\n')
    with pytest.raises(ConfigError, match='list.yaml'):
        load_scenario(listing)
    no_shared = tmp_path / 'node_only.yaml'
    no_shared.write_text('plant:\n  ros__parameters:\n    substeps: 3\n')
    with pytest.raises(ConfigError, match='node_only.yaml'):
        load_scenario(no_shared)
    with pytest.raises(ConfigError, match='absent.yaml'):
        load_scenario(tmp_path / 'absent.yaml')


# Scalars rcl reads as doubles but YAML 1.1 (PyYAML's safe_load) reads as strings.
RCL_FLOATS = [('1e-6', 1e-6), ('1E3', 1000.0), ('.5', 0.5), ('-2e-3', -2e-3)]


@pytest.mark.parametrize('text, value', RCL_FLOATS + [
    ('+1.5', 1.5), ('5.', 5.0), ('-.5', -0.5), ('1.0e+06', 1e6), ('2.5E-3', 2.5e-3)])
def test_override_reads_floats_as_rcl(text, value):
    """
    An override value in any form rcl takes as a double is a float.
    """
    name, parsed = parse_override(f'plant.encoder_resolution:={text}')
    assert name == 'plant.encoder_resolution'
    assert type(parsed) is float and parsed == value


@pytest.mark.parametrize('text, value', [('.inf', math.inf), ('-.inf', -math.inf),
                                         ('+.Inf', math.inf)])
def test_override_reads_yaml_infinity(text, value):
    """
    The YAML infinity and NaN forms are still floats.
    """
    assert parse_override(f'controller.q:={text}')[1] == value
    assert math.isnan(parse_override('controller.q:=.nan')[1])


@pytest.mark.parametrize('text, value', [('200', 200), ('-3', -3), ('+7', 7), ('0', 0)])
def test_override_integers_stay_int(text, value):
    """
    A plain integer stays int (rcl reads it as an integer before trying a double).
    """
    parsed = parse_override(f'samples_per_trial:={text}')[1]
    assert type(parsed) is int and parsed == value


@pytest.mark.parametrize('text', ["'1e-6'", '"1E3"', '1e', 'e3', '1_000.5'])
def test_override_non_doubles_stay_strings(text):
    """
    Quoted numbers, bare exponents and YAML 1.1 underscores are strings, as in rcl.
    """
    assert isinstance(parse_override(f'plant.flexure_sign:={text}')[1], str)


def scenario_with(tmp_path, name, text):
    """
    Write the packaged scenario's text with the value of ``name: 0.0`` (its only one) replaced.
    """
    source = default_scenario_path().read_text()
    old = f' {name}: 0.0 '
    assert source.count(old) == 1, name
    path = tmp_path / 'scenario.yaml'
    path.write_text(source.replace(old, f' {name}: {text} '))
    return path


@pytest.mark.parametrize('text, value', RCL_FLOATS)
def test_scenario_file_reads_floats_as_rcl(tmp_path, text, value):
    """
    A value in the scenario file in a form rcl takes as a double is a float.
    """
    path = scenario_with(tmp_path, 'encoder_resolution', text)
    params = read_parameter_file(path)[SHARED_BLOCK]
    parsed = params['plant.encoder_resolution']
    assert type(parsed) is float and parsed == value
    # Integers in the same file stay int.
    assert type(params['samples_per_trial']) is int and params['samples_per_trial'] == 1500
    assert type(params['plant.substeps']) is int
    if value > 0.0:
        assert load_scenario(path).plant.encoder_resolution == value


def test_exponent_override_loads():
    """
    ``--set plant.encoder_resolution:=1e-6`` loads (it was refused as a string).
    """
    scenario = load_scenario(None, ['plant.encoder_resolution:=1e-6'])
    assert scenario.plant.encoder_resolution == 1e-6
    assert load_scenario(None, ['plant.k_v:=8.6937E3']).plant.k_v == 8693.7


FINGERPRINT = load_scenario().learning_fingerprint()


def sample_memory(trial=3, samples=40):
    """
    Return a memory with awkward floats: random, tiny, huge, negative zero, subnormal.
    """
    profile = np.random.default_rng(5).normal(size=(samples, 3))
    profile[0] = (-0.0, 5e-324, 1.7976931348623157e308)
    profile[1] = (1.0 / 3.0, -1e-300, 0.1)
    return LearningMemory(trial, profile, FINGERPRINT)


def test_memory_round_trip_is_bit_exact(tmp_path):
    """
    save_memory then load_memory returns the same trial, fingerprint and bits.
    """
    memory = sample_memory()
    path = save_memory(memory, tmp_path)
    assert path == tmp_path / memory_file_name(3)
    assert path.name == 'memory_for_trial_0003.json'
    loaded = load_memory(path)
    assert loaded.trial == 3
    assert loaded.fingerprint == FINGERPRINT
    assert loaded.profile.shape == memory.profile.shape
    assert loaded.profile.tobytes() == memory.profile.tobytes()
    assert loaded.axis('y').tobytes() == memory.profile[:, 2].tobytes()
    loaded.check_for(3, 40, FINGERPRINT, str(path))


def test_memory_is_read_only():
    """
    The stored profile cannot be modified in place (it is a private copy).
    """
    source = np.zeros((5, 3))
    memory = LearningMemory(2, source, FINGERPRINT)
    source[0, 0] = 1.0
    assert memory.profile[0, 0] == 0.0
    with pytest.raises(ValueError):
        memory.profile[0, 0] = 1.0


def stored_document(tmp_path):
    """
    Save the sample memory; return (path, its JSON document).
    """
    path = save_memory(sample_memory(), tmp_path)
    return path, json.loads(path.read_text())


def reseal(document):
    """
    Recompute the document's SHA-256 over its payload so that only the edit is wrong.
    """
    payload = {key: document[key] for key in ('trial', 'fingerprint', 'samples', 'axes')}
    document['sha256'] = hashlib.sha256(
        json.dumps(payload, sort_keys=True).encode()).hexdigest()
    return document


def test_reseal_reproduces_stored_checksum(tmp_path):
    """
    The checksum scheme used by :func:`reseal` is the file's (so resealed edits pass it).
    """
    path, document = stored_document(tmp_path)
    assert reseal(dict(document))['sha256'] == document['sha256']


def assert_refused(path, needle=''):
    """
    Assert load_memory refuses the file with an InvalidMemory naming it (and ``needle``).
    """
    with pytest.raises(InvalidMemory) as info:
        load_memory(path)
    assert str(path) in str(info.value)
    assert needle in str(info.value)


def test_flipped_digit_is_a_checksum_mismatch(tmp_path):
    """
    Changing one digit of one value keeps valid JSON but breaks the checksum.
    """
    path, _ = stored_document(tmp_path)
    text = path.read_text()
    # The first digit after a decimal point inside the axes: flipping it stays a number.
    at = text.index('.', text.index('"axes"')) + 1
    assert text[at].isdigit()
    flipped = text[:at] + str((int(text[at]) + 1) % 10) + text[at + 1:]
    path.write_text(flipped)
    json.loads(flipped)
    assert_refused(path, 'checksum')


def test_truncated_file(tmp_path):
    """
    A file cut short (as by a crash without atomic writes) is refused.
    """
    path, _ = stored_document(tmp_path)
    text = path.read_text()
    path.write_text(text[:len(text) // 2])
    assert_refused(path)


def test_empty_and_missing_files(tmp_path):
    """
    An empty file and an absent file are refused with their path.
    """
    empty = tmp_path / memory_file_name(2)
    empty.write_text('')
    assert_refused(empty)
    assert_refused(tmp_path / memory_file_name(9))


def test_wrong_format(tmp_path):
    """
    A JSON file of another format is refused.
    """
    path, document = stored_document(tmp_path)
    document['format'] = 'gist-ilc-memory/0'
    path.write_text(json.dumps(document))
    assert_refused(path, 'gist-ilc-memory/1')
    path.write_text(json.dumps([1.0, 2.0]))
    assert_refused(path, 'gist-ilc-memory/1')


def test_missing_checksum(tmp_path):
    """
    A document without its checksum is refused naming the missing field.
    """
    path, document = stored_document(tmp_path)
    del document['sha256']
    path.write_text(json.dumps(document))
    assert_refused(path, 'sha256')


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
def test_non_finite_values(tmp_path, bad):
    """
    NaN or infinite values with a valid checksum are still refused.
    """
    path, document = stored_document(tmp_path)
    document['axes']['x2'][7] = bad
    path.write_text(json.dumps(reseal(document)))
    assert_refused(path, 'non-finite')


def test_length_mismatch_in_file(tmp_path):
    """
    An axis shorter than the declared sample count is refused even when resealed.
    """
    path, document = stored_document(tmp_path)
    document['axes']['y'].pop()
    path.write_text(json.dumps(reseal(document)))
    assert_refused(path, 'lengths')


def test_non_finite_profile_in_memory():
    """
    A LearningMemory cannot be built with NaN, a wrong shape or trial < 1.
    """
    with pytest.raises(InvalidMemory, match='non-finite'):
        LearningMemory(2, np.full((4, 3), np.nan), FINGERPRINT)
    with pytest.raises(InvalidMemory, match='shape'):
        LearningMemory(2, np.zeros((4, 2)), FINGERPRINT)
    with pytest.raises(InvalidMemory, match='trial'):
        LearningMemory(0, np.zeros((4, 3)), FINGERPRINT)


@pytest.mark.parametrize('trial, samples, fingerprint, needle', [
    (4, 40, FINGERPRINT, 'trial 3, not 4'),
    (3, 41, FINGERPRINT, '40 samples, expected 41'),
    (3, 40, 'f' * 64, 'another configuration'),
])
def test_check_for_mismatch(tmp_path, trial, samples, fingerprint, needle):
    """
    A stored memory for another trial, length or configuration is refused naming the file.
    """
    path = save_memory(sample_memory(), tmp_path)
    loaded = load_memory(path)
    with pytest.raises(InvalidMemory) as info:
        loaded.check_for(trial, samples, fingerprint, str(path))
    assert str(path) in str(info.value)
    assert needle in str(info.value)


def test_fingerprint_tracks_learning_configuration():
    """
    The fingerprint changes with gains, Ts and N, but not with plant parameters.
    """
    base = load_scenario()
    assert load_scenario(overrides=['controller.beta:=0.2']).learning_fingerprint() \
        != FINGERPRINT
    assert load_scenario(overrides=['sample_time:=0.002']).learning_fingerprint() \
        != FINGERPRINT
    assert load_scenario(overrides=['samples_per_trial:=1000',
                                    'timing.allow_short_trial:=true']).learning_fingerprint() \
        != FINGERPRINT
    assert load_scenario(overrides=['plant.k_v:=1.0']).learning_fingerprint() == FINGERPRINT
    assert base.learning_fingerprint() == FINGERPRINT


def test_atomic_write_leaves_no_temp_files(tmp_path):
    """
    atomic_write_text replaces the file and leaves nothing else, also when it fails.
    """
    target = tmp_path / 'summary.json'
    atomic_write_text(target, 'first\n')
    atomic_write_text(target, 'second\n')
    assert target.read_text() == 'second\n'
    assert [p.name for p in tmp_path.iterdir()] == ['summary.json']
    with pytest.raises(TypeError):
        atomic_write_text(target, 12345)
    assert target.read_text() == 'second\n'
    assert [p.name for p in tmp_path.iterdir()] == ['summary.json']


def test_save_memory_leaves_no_temp_files(tmp_path):
    """
    Saving memories one after another leaves exactly one file per memory.
    """
    for trial in (2, 3, 3):
        save_memory(LearningMemory(trial, np.ones((6, 3)) * trial, FINGERPRINT), tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == [memory_file_name(2),
                                                          memory_file_name(3)]


@pytest.mark.parametrize('trial', [0, 'abc'])
def test_invalid_trial_in_file_names_the_file(tmp_path, trial):
    """
    A resealed file with an impossible trial number is refused naming the file.
    """
    path, document = stored_document(tmp_path)
    document['trial'] = trial
    path.write_text(json.dumps(reseal(document)))
    assert_refused(path, 'trial')


NON_FINITE = [math.nan, math.inf, -math.inf]


def bypassed_memory(bad, trial=3):
    """
    Return a memory whose profile was replaced after its checks, holding ``bad``.
    """
    memory = LearningMemory(trial, np.zeros((6, 3)), FINGERPRINT)
    profile = np.zeros((6, 3))
    profile[4, 1] = bad
    object.__setattr__(memory, 'profile', profile)
    return memory


class UncheckedMemory(LearningMemory):
    """
    A LearningMemory whose construction skips every check.
    """

    def __post_init__(self) -> None:
        """
        Keep the profile as given.
        """
        object.__setattr__(self, 'profile', np.array(self.profile, dtype=float))


@pytest.mark.parametrize('bad', NON_FINITE)
def test_encode_refuses_non_finite_on_its_own(bad):
    """
    encode_memory refuses NaN or inf itself, however the memory got past its checks.
    """
    with pytest.raises(InvalidMemory, match='trial 3: non-finite'):
        encode_memory(bypassed_memory(bad))
    with pytest.raises(InvalidMemory, match='trial 5: non-finite'):
        encode_memory(UncheckedMemory(5, np.full((4, 3), bad), FINGERPRINT))
    # Nor elsewhere in the document: json.dumps is called with allow_nan=False.
    with pytest.raises(InvalidMemory, match='trial 2'):
        encode_memory(LearningMemory(2, np.zeros((4, 3)), FINGERPRINT), {'beta': bad})


@pytest.mark.parametrize('bad', NON_FINITE)
def test_save_refuses_non_finite_and_keeps_the_old_file(tmp_path, bad):
    """
    save_memory of a non-finite memory names the file and the trial and writes nothing.
    """
    good = save_memory(sample_memory(), tmp_path)
    before = good.read_bytes()
    with pytest.raises(InvalidMemory) as info:
        save_memory(bypassed_memory(bad), tmp_path)
    assert str(good) in str(info.value) and 'trial 3' in str(info.value)
    assert good.read_bytes() == before
    with pytest.raises(InvalidMemory, match=memory_file_name(4)):
        save_memory(UncheckedMemory(4, np.full((4, 3), bad), FINGERPRINT), tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == [good.name]


@pytest.mark.parametrize('token', ['NaN', 'Infinity', '-Infinity', '1e999', '-1e999'])
@pytest.mark.parametrize('resealed', [True, False])
def test_load_refuses_non_finite_tokens(tmp_path, token, resealed):
    """
    A hand-edited file with a NaN or infinite value is refused naming the file.

    With the checksum recomputed over the edit only the value is wrong; with it stale the
    value is still what is reported.
    """
    path, document = stored_document(tmp_path)
    if resealed:
        document['axes']['x1'][5] = float(token)
        reseal(document)
    document['axes']['x1'][5] = 'PLACEHOLDER'
    path.write_text(json.dumps(document).replace('"PLACEHOLDER"', token))
    text = path.read_text()
    assert f', {token},' in text
    # Read leniently (as json.loads does by default), the checksum holds or is stale.
    lenient = json.loads(text)
    assert (reseal(dict(lenient))['sha256'] == lenient['sha256']) is resealed
    with pytest.raises(InvalidMemory) as info:
        load_memory(path)
    message = str(info.value)
    assert str(path) in message
    assert f'non-finite value {token}' in message
