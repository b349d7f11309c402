"""
The learning memory: one u_ilc profile per axis, handed from trial i to trial i + 1.

On disk each memory is a JSON file that carries its trial number, the fingerprint of
the configuration it was learned under, and a SHA-256 checksum of its payload. It is
written atomically (temp file, flush, fsync, rename, fsync of the folder), so a crash
leaves either the old file or the new one. A file that fails any check is refused
with an error that names it; it is never used silently.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gantry_sim.plant import AXES

FORMAT = 'gist-ilc-memory/1'


class InvalidMemory(ValueError):
    """A memory profile or file is invalid: wrong length, non-finite, mismatched."""


@dataclass(frozen=True)
class LearningMemory:
    """
    m_i: the feedforward current (A) for trial ``trial``, shape (N, 3) in axis order.

    ``fingerprint`` identifies the gains, Ts and N it was learned with.
    """

    trial: int
    profile: np.ndarray
    fingerprint: str

    def __post_init__(self) -> None:
        """Check shape and finiteness; keep a private read-only copy."""
        profile = np.array(self.profile, dtype=float)
        if profile.ndim != 2 or profile.shape[1] != len(AXES):
            raise InvalidMemory(f'memory for trial {self.trial}: shape {profile.shape}, '
                                f'expected (N, {len(AXES)})')
        if not np.all(np.isfinite(profile)):
            raise InvalidMemory(f'memory for trial {self.trial}: non-finite values')
        if self.trial < 1:
            raise InvalidMemory(f'memory trial {self.trial}: trials are numbered from 1')
        profile.setflags(write=False)
        object.__setattr__(self, 'profile', profile)

    @classmethod
    def zeros(cls, samples: int, fingerprint: str) -> 'LearningMemory':
        """Return m_1 = 0, the memory before any learning."""
        return cls(1, np.zeros((samples, len(AXES))), fingerprint)

    def axis(self, name: str) -> np.ndarray:
        """Return the profile of one axis ('x1', 'x2' or 'y')."""
        return self.profile[:, AXES.index(name)]

    def check_for(self, trial: int, samples: int, fingerprint: str, source: str) -> None:
        """Raise :class:`InvalidMemory` unless this memory fits trial/N/config."""
        if self.trial != trial:
            raise InvalidMemory(f'{source}: memory is for trial {self.trial}, not {trial}')
        if self.profile.shape[0] != samples:
            raise InvalidMemory(
                f'{source}: memory has {self.profile.shape[0]} samples, expected {samples}')
        if self.fingerprint != fingerprint:
            raise InvalidMemory(f'{source}: memory was learned under another configuration '
                                '(gains, Ts or N differ)')


def _payload(memory: LearningMemory) -> dict:
    return {
        'trial': memory.trial,
        'fingerprint': memory.fingerprint,
        'samples': int(memory.profile.shape[0]),
        'axes': {name: [float(v) for v in memory.axis(name)] for name in AXES},
    }


def _digest(payload: dict) -> str:
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()


def memory_file_name(trial: int) -> str:
    """Return the file name of the memory m_trial."""
    return f'memory_for_trial_{trial:04d}.json'


def atomic_write_text(path: Path, text: str) -> None:
    """Write text so that readers see the old file or the whole new one, never a part."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f'.{path.name}.', dir=path.parent)
    try:
        with os.fdopen(fd, 'w') as handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)


def save_memory(memory: LearningMemory, folder: Path) -> Path:
    """Store a memory atomically in ``folder``; return its path."""
    payload = _payload(memory)
    document = {'format': FORMAT, 'sha256': _digest(payload), **payload}
    path = Path(folder) / memory_file_name(memory.trial)
    atomic_write_text(path, json.dumps(document))
    return path


def load_memory(path: Path) -> LearningMemory:
    """Load a memory file, checking format, checksum, shape and values."""
    path = Path(path)
    try:
        document = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise InvalidMemory(f'{path}: unreadable memory file: {exc}') from exc
    if not isinstance(document, dict) or document.get('format') != FORMAT:
        raise InvalidMemory(f'{path}: not a {FORMAT} file')
    try:
        payload = {key: document[key] for key in ('trial', 'fingerprint', 'samples', 'axes')}
        stored = document['sha256']
    except KeyError as exc:
        raise InvalidMemory(f'{path}: missing field {exc}') from None
    if _digest(payload) != stored:
        raise InvalidMemory(f'{path}: checksum mismatch (corrupted or edited file)')
    try:
        columns = [payload['axes'][name] for name in AXES]
        if any(len(c) != payload['samples'] for c in columns):
            raise InvalidMemory(f'{path}: axis lengths differ from samples')
        if not all(isinstance(v, float) and math.isfinite(v) for c in columns for v in c):
            raise InvalidMemory(f'{path}: non-numeric or non-finite values')
        return LearningMemory(int(payload['trial']), np.array(columns).T,
                              str(payload['fingerprint']))
    except (KeyError, TypeError) as exc:
        raise InvalidMemory(f'{path}: malformed memory payload: {exc}') from None
