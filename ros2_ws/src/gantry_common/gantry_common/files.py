"""
File helpers every layer may use: an atomic text write, file modes, how a failed write is told.

A results folder, a memory file or a report is written so that a reader sees the old file
or the whole new one, never a part (:func:`atomic_write_text`); a failed write is named on
the console as ``<what the OS said>: <path>`` (:func:`describe_os_error`). Everything a tool
writes gets the user's permissions only, whatever the umask: folders :data:`DIR_MODE`, files
:data:`FILE_MODE` (:func:`private_outputs`, :func:`make_private`).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import Iterator

DIR_MODE = 0o750
"""Mode of every folder a tool writes."""
FILE_MODE = 0o600
"""Mode of every file a tool writes (figures, logs, bags and studies included)."""
PRIVATE_UMASK = 0o077
"""The umask while a tool writes: nothing is readable by others even before the end."""


def make_private(root: Path | str) -> None:
    """Give ``root`` and all under it DIR_MODE (folders) and FILE_MODE (files); skip links."""
    root = Path(root)
    if root.is_symlink() or not root.exists():
        return
    if not root.is_dir():
        os.chmod(root, FILE_MODE)
        return
    os.chmod(root, DIR_MODE)
    for folder, dirs, files in os.walk(root):
        for name, mode in [(d, DIR_MODE) for d in dirs] + [(f, FILE_MODE) for f in files]:
            path = os.path.join(folder, name)
            if not os.path.islink(path):
                os.chmod(path, mode)


def _is_ours(root: Path, markers: tuple[str, ...]) -> bool:
    """Return True if ``root`` is absent, an empty folder, or a folder holding a marker."""
    if not root.exists():
        return True
    return root.is_dir() and not root.is_symlink() and (
        not any(root.iterdir()) or any((root / name).is_file() for name in markers))


@contextlib.contextmanager
def private_outputs(*roots: Path | str | None, markers: tuple[str, ...] = ()) -> Iterator[None]:
    """
    Write under PRIVATE_UMASK; on every way out, :func:`make_private` each root that is ours.

    Libraries that create files themselves (matplotlib, SQLite, rosbag2, the node logs) then
    follow the same rule as the results folder's own writes. A root is ours if it was absent
    or empty on entry, or held one of ``markers`` (a tool's own record, such as
    summary.json): a folder the tool refused, or someone else's, is never touched.
    """
    owned = [Path(root) for root in roots
             if root is not None and _is_ours(Path(root), markers)]
    previous = os.umask(PRIVATE_UMASK)
    try:
        yield
    finally:
        os.umask(previous)
        for root in owned:
            with contextlib.suppress(OSError):  # a folder removed meanwhile
                make_private(root)


def describe_os_error(exc: BaseException, path: Path | str | None = None) -> str:
    """
    Return ``<what the OS said>: <path>`` for a failed write, as the console shows it.

    ``exc`` is the OSError, or an error caused by one (its cause or context is searched);
    ``path`` names the file when the error does not (a write to an open file).
    """
    found: BaseException | None = exc
    while found is not None and not isinstance(found, OSError):
        found = found.__cause__ or found.__context__
    if found is None:
        return f'{exc}: {path}' if path is not None else str(exc)
    what = found.strerror or str(found)
    where = found.filename if found.filename is not None else path
    return f'{what}: {where}' if where is not None else what


def atomic_write_text(path: Path, text: str) -> None:
    """
    Write text so that readers see the old file or the whole new one, never a part.

    On any failure (a full disk, say) the temp file is removed and the old file stays as
    it was; the OSError raised names ``path``.
    """
    path = Path(path)
    tmp = None
    try:
        fd, tmp = tempfile.mkstemp(prefix=f'.{path.name}.', dir=path.parent)
        with os.fdopen(fd, 'w') as handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
        tmp = None
        dir_fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)
    except OSError as exc:
        if exc.filename is None:
            raise OSError(exc.errno, exc.strerror, str(path)) from exc
        raise
    finally:
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)
