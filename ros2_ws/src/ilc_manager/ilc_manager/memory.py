"""
Persistence of the learning memory: one file per trial, written atomically.

Each file is the memory document of :mod:`gist_controller.memory` (trial number,
configuration fingerprint, SHA-256 checksum). It is written atomically (temp file,
flush, fsync, rename, fsync of the folder), so a crash leaves either the old file or the
new one. A file that fails any check is refused with an error that names it; it is
never used silently.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from gist_controller.memory import (AXES, InvalidMemory, LearningMemory, decode_memory,
                                    encode_memory)

__all__ = ['AXES', 'InvalidMemory', 'LearningMemory', 'atomic_write_text', 'load_memory',
           'memory_file_name', 'save_memory']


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


def save_memory(memory: LearningMemory, folder: Path,
                learned_under: dict | None = None) -> Path:
    """
    Store a memory atomically in ``folder``; return its path.

    Raises :class:`InvalidMemory` naming the file, and writes nothing, if the memory
    cannot be encoded (a NaN or infinite value).
    """
    path = Path(folder) / memory_file_name(memory.trial)
    try:
        text = encode_memory(memory, learned_under)
    except InvalidMemory as exc:
        raise InvalidMemory(f'{path}: {exc}') from None
    atomic_write_text(path, text)
    return path


def load_memory(path: Path) -> LearningMemory:
    """Load a memory file, checking format, checksum, shape and values."""
    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise InvalidMemory(f'{path}: unreadable memory file: {exc}') from None
    return decode_memory(text, str(path))
