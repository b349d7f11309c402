"""
The graph's Fast DDS profile (``config/fastdds.xml`` of this package), free of ROS.

:func:`dds_environment` points ``FASTRTPS_DEFAULT_PROFILES_FILE`` at it unless the
environment names a profile already: the user's own profile always wins.
:func:`lease_duration` reads the participant lease the profile sets.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

PROFILE_FILE = 'fastdds.xml'
PROFILE_VARIABLE = 'FASTRTPS_DEFAULT_PROFILES_FILE'


def profile_path() -> Path:
    """Return the packaged profile: in the install's share folder, else in the source tree."""
    here = Path(__file__).resolve()
    candidates = [here.parents[1] / 'config' / PROFILE_FILE]
    # <prefix>/lib/pythonX.Y/site-packages/gantry_common/dds.py -> <prefix>/share/...
    if len(here.parents) > 4:
        candidates.insert(0, here.parents[4] / 'share' / 'gantry_common' / 'config'
                          / PROFILE_FILE)
    for path in candidates:
        if path.is_file():
            return path
    raise FileNotFoundError(f'{PROFILE_FILE} not found in: '
                            + ', '.join(str(p) for p in candidates) + '; run make build')


def dds_environment(env: dict[str, str]) -> dict[str, str]:
    """Set the graph's profile in ``env`` (in place) unless one is set; return ``env``."""
    if not env.get(PROFILE_VARIABLE):
        env[PROFILE_VARIABLE] = str(profile_path())
    return env


def lease_duration(path: Path | None = None) -> float:
    """
    Return the participant lease of a Fast DDS profile (default: the packaged one) [s].

    A participant that announces nothing for this long is dropped by every other one.
    """
    path = profile_path() if path is None else path
    for element in ET.parse(path).getroot().iter():
        if element.tag.rpartition('}')[2] == 'leaseDuration':
            parts = {child.tag.rpartition('}')[2]: float(child.text or 0) for child in element}
            return parts.get('sec', 0.0) + parts.get('nanosec', 0.0) * 1e-9
    raise ValueError(f'{path}: no leaseDuration')
