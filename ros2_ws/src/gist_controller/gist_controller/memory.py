"""
The learning memory m_i and its document format, on the wire and on disk.

m_i is the feedforward current (A) of every axis for trial i, shape (N, 3) in axis
order (x1, x2, y). A memory document is JSON: its trial number, the fingerprint of the
configuration it was learned under, the sample count and one list per axis, plus a
SHA-256 checksum of that payload. Floats are written with ``repr``, which round-trips
exactly. JSON has no NaN or infinity, so neither is ever written nor read (Python's json
would otherwise do both). The controller accepts only a document that passes every check;
the manager stores the same document on disk.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass

import numpy as np

from gantry_common.interface import AXES

FORMAT = 'gist-ilc-memory/1'


class InvalidMemory(ValueError):
    """A memory profile or document is invalid: wrong length, non-finite, mismatched."""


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
        if profile.ndim != 2 or profile.shape[1] != len(AXES) or profile.shape[0] < 1:
            raise InvalidMemory(f'memory for trial {self.trial}: shape {profile.shape}, '
                                f'expected (N, {len(AXES)})')
        if not np.all(np.isfinite(profile)):
            raise InvalidMemory(f'memory for trial {self.trial}: non-finite values')
        if isinstance(self.trial, bool) or not isinstance(self.trial, int) or self.trial < 1:
            raise InvalidMemory(f'memory trial {self.trial!r}: trials are numbered from 1')
        profile.setflags(write=False)
        object.__setattr__(self, 'profile', profile)

    @classmethod
    def zeros(cls, samples: int, fingerprint: str) -> 'LearningMemory':
        """Return m_1 = 0, the memory before any learning."""
        return cls(1, np.zeros((samples, len(AXES))), fingerprint)

    @property
    def samples(self) -> int:
        """Return N, the number of samples."""
        return int(self.profile.shape[0])

    def axis(self, name: str) -> np.ndarray:
        """Return the profile of one axis: x1, x2 or y."""
        return self.profile[:, AXES.index(name)]

    def check_for(self, trial: int, samples: int, fingerprint: str | None,
                  source: str) -> None:
        """
        Raise :class:`InvalidMemory` unless this memory fits the trial, N and config.

        ``fingerprint=None`` skips the configuration check.
        """
        if self.trial != trial:
            raise InvalidMemory(f'{source}: memory is for trial {self.trial}, not {trial}')
        if self.samples != samples:
            raise InvalidMemory(
                f'{source}: memory has {self.samples} samples, expected {samples}')
        if fingerprint is not None and self.fingerprint != fingerprint:
            raise InvalidMemory(f'{source}: memory was learned under another configuration '
                                '(gains, Ts or N differ)')


def _payload(memory: LearningMemory, learned_under: dict | None) -> dict:
    payload = {
        'trial': memory.trial,
        'fingerprint': memory.fingerprint,
        'samples': memory.samples,
        'axes': {name: memory.axis(name).tolist() for name in AXES},
    }
    if learned_under is not None:
        payload['learned_under'] = learned_under
    return payload


def _digest(payload: dict) -> str:
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()


def encode_memory(memory: LearningMemory, learned_under: dict | None = None) -> str:
    """
    Return the JSON document of a memory, with its checksum.

    ``learned_under`` (gains, Ts, N in plain words) is stored beside the fingerprint so a
    reader can see which configuration a file belongs to. Raises :class:`InvalidMemory`
    if any value is NaN or infinite.
    """
    # Checked here too, not only in LearningMemory: a subclass or a replaced profile must
    # not reach the disk or the wire with a value no reader accepts.
    if not np.all(np.isfinite(np.asarray(memory.profile, dtype=float))):
        raise InvalidMemory(f'memory for trial {memory.trial}: non-finite values, not encoded')
    payload = _payload(memory, learned_under)
    try:
        return json.dumps({'format': FORMAT, 'sha256': _digest(payload), **payload},
                          allow_nan=False)
    except ValueError as exc:
        # A non-finite value elsewhere, e.g. in learned_under.
        raise InvalidMemory(f'memory for trial {memory.trial}: {exc}, not encoded') from None


def _refuse_constant(token: str) -> float:
    """Refuse the NaN, Infinity and -Infinity tokens that json.loads would accept."""
    raise InvalidMemory(f'non-finite value {token} (a memory holds finite floats only)')


def _finite_float(token: str) -> float:
    """Parse a JSON number as float, refusing one that overflows to infinity (1e999)."""
    value = float(token)
    if not math.isfinite(value):
        raise InvalidMemory(f'non-finite value {token} (a memory holds finite floats only)')
    return value


def decode_memory(text: str, source: str) -> LearningMemory:
    """
    Parse and check a memory document; ``source`` names it in every error.

    Checks the format tag, the checksum, the lengths and that every value is a finite
    float. Raises :class:`InvalidMemory` on any failure.
    """
    try:
        document = json.loads(text, parse_constant=_refuse_constant, parse_float=_finite_float)
    except InvalidMemory as exc:
        # Before the checksum: a stale checksum must not hide that the values are unusable.
        raise InvalidMemory(f'{source}: {exc}') from None
    except ValueError as exc:
        raise InvalidMemory(f'{source}: not a JSON memory document: {exc}') from None
    if not isinstance(document, dict) or document.get('format') != FORMAT:
        raise InvalidMemory(f'{source}: not a {FORMAT} document')
    try:
        payload = {key: document[key] for key in ('trial', 'fingerprint', 'samples', 'axes')}
        if 'learned_under' in document:
            payload['learned_under'] = document['learned_under']
        stored = document['sha256']
    except KeyError as exc:
        raise InvalidMemory(f'{source}: missing field {exc}') from None
    if _digest(payload) != stored:
        raise InvalidMemory(f'{source}: checksum mismatch (corrupted or edited document)')
    try:
        columns = [payload['axes'][name] for name in AXES]
        if any(len(c) != payload['samples'] for c in columns):
            raise InvalidMemory(f'{source}: axis lengths differ from samples')
        if not all(isinstance(v, float) and math.isfinite(v) for c in columns for v in c):
            raise InvalidMemory(f'{source}: non-numeric or non-finite values')
        return LearningMemory(payload['trial'], np.array(columns).T, str(payload['fingerprint']))
    except InvalidMemory as exc:
        raise InvalidMemory(f'{source}: {exc}') from None
    except (KeyError, TypeError, ValueError) as exc:
        raise InvalidMemory(f'{source}: malformed memory payload: {exc}') from None
