"""The manager's run options: one typed record, validated from its specs."""

import dataclasses

import pytest

from gantry_common.spec import ConfigError, spec_of
from ilc_manager.run_options import BAG_STORAGES, RunOptions


def test_every_option_has_a_default_a_description_and_timeouts_a_unit():
    """Declared once: default, description, and seconds for every time."""
    for field in dataclasses.fields(RunOptions):
        spec = spec_of(field)
        assert field.default is not dataclasses.MISSING and spec.description
        if field.name.endswith(('_timeout', '_settle')):
            assert spec.unit == 's' and isinstance(field.default, float)
    options = RunOptions(output_dir='out')
    assert (options.service_timeout, options.max_attempts, options.bag_storage) == \
        (10.0, 3, 'mcap')
    assert RunOptions.default('service_timeout') == 10.0


@pytest.mark.parametrize('values, message', [
    ({}, 'output_dir is not set'),
    ({'output_dir': 'o', 'trials': 0}, 'trials = 0: must be >= 1'),
    ({'output_dir': 'o', 'service_timeout': 0.0}, 'service_timeout = 0.0: must be > 0'),
    ({'output_dir': 'o', 'bag_storage': 'zip'}, "bag_storage = 'zip': must be one of"),
    ({'output_dir': 'o', 'respawn': 1}, 'respawn: expected true or false'),
    ({'output_dir': 'o', 'plant_timeout': float('nan')}, 'plant_timeout: must be finite'),
])
def test_a_bad_option_is_refused_naming_it(values, message):
    """Each refusal names the option and what it must be."""
    with pytest.raises(ConfigError, match=message):
        RunOptions(**values)


def test_the_bag_storages_are_the_bag_writers():
    """The option's choices are what the bag writer can write, and none."""
    from ilc_manager.bag_writer import BAG_STORAGES as WRITER_STORAGES
    assert set(BAG_STORAGES) == set(WRITER_STORAGES)
