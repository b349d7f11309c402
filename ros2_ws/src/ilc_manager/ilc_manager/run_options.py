"""
The manager's run options, free of ROS: one typed, validated record.

Each option is a spec'd field with its default, unit, range and description (as the
scenario's values are, :mod:`gantry_common.spec`); the manager node declares them as
read-only ROS parameters from these specs and reads them back as one :class:`RunOptions`.
"""

from __future__ import annotations

from dataclasses import dataclass

from gantry_common import interface as api
from gantry_common.spec import ConfigError, option, validate_fields

BAG_STORAGES = ('mcap', 'sqlite3', 'none')
"""What a run may ask for: a rosbag2 storage, or no bags."""


@dataclass(frozen=True)
class RunOptions:
    """How the manager runs an experiment (not part of the scenario)."""

    trials: int = option(8, 'Number of trials to run, then exit', low=1)
    output_dir: str = option('', 'Results folder (new or empty); required')
    bag_storage: str = option('mcap', 'Rosbag per trial: ' + ', '.join(BAG_STORAGES),
                              choices=BAG_STORAGES)
    startup_timeout: float = option(30.0, 'Wait this long for the other nodes', 's',
                                    low=0.0, low_open=True)
    service_timeout: float = option(10.0, 'Deadline of each reset/start exchange', 's',
                                    low=0.0, low_open=True)
    trial_timeout: float = option(120.0, 'Deadline of one trial (wall clock)', 's',
                                  low=0.0, low_open=True)
    plant_timeout: float = option(
        1.0, 'No new sample and no abort for this long during a trial: ask the plant; no '
        'answer means it is gone (wall clock)', 's', low=0.0, low_open=True)
    max_attempts: int = option(3, 'Attempts per trial when the plant aborts it', low=1)
    recovery_timeout: float = option(
        30.0, 'After an abort, wait this long for the graph to be whole again', 's',
        low=0.0, low_open=True)
    foreign_timeout: float = option(
        5.0, 'Before an attempt, wait this long for foreign publishers to leave the graph, '
        'then fail', 's', low=0.0)
    discovery_settle: float = option(
        3.0, 'Give DDS discovery this long to reveal every publisher before the first '
        'attempt (counted from start-up) and after an aborted one: a participant that was '
        'there first can take one announcement period (3 s in Fast DDS) to be seen', 's',
        low=0.0)
    resume: bool = option(False, 'Complete an unfinished run in output_dir')
    respawn: bool = option(
        False, 'A supervisor (gantry-experiment --respawn) restarts nodes that exit or '
        'stall: report a node that does not answer for service_timeout (an '
        f'"{api.MANAGER_STALL_PREFIX}" line) and wait recovery_timeout for its '
        'replacement, instead of failing the run')
    fault_pause_at: str = option(
        '', 'Fault injection, off when empty: PHASE:TRIAL,... holds the first attempt of '
        f'TRIAL at PHASE (announce, reset, start, records) until {api.FAULT_CONTINUE} is '
        'called')

    @classmethod
    def default(cls, name: str) -> object:
        """Return the default of option ``name``."""
        return cls.__dataclass_fields__[name].default

    def __post_init__(self) -> None:
        """Validate every option; output_dir must be set."""
        validate_fields(self, '')
        if not self.output_dir:
            raise ConfigError('output_dir is not set (-p output_dir:=DIR)')
