"""
The file helpers: a failed atomic write leaves the old file, an OS error is told with its path.

The faults are injected (ENOSPC, EROFS, EIO, EACCES raised where the bytes would go).
"""

import errno
import os

import pytest

from gantry_common import files
from gantry_common.files import atomic_write_text, describe_os_error


def test_a_failed_atomic_write_leaves_the_old_file_and_no_temp_file(tmp_path, monkeypatch):
    """A write that fails midway: the old file unchanged, the temp file gone, the path named."""
    path = tmp_path / 'summary.json'
    path.write_text('old')
    real_fsync = os.fsync

    def full(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    monkeypatch.setattr(files.os, 'fsync', full)
    with pytest.raises(OSError) as caught:
        atomic_write_text(path, 'new' * 1000)
    monkeypatch.setattr(files.os, 'fsync', real_fsync)
    assert caught.value.errno == errno.ENOSPC and caught.value.filename == str(path)
    assert path.read_text() == 'old'
    assert [p.name for p in tmp_path.iterdir()] == ['summary.json']


@pytest.mark.parametrize('code', [errno.ENOSPC, errno.EIO, errno.EROFS, errno.EACCES])
def test_the_os_error_is_described_with_its_path(tmp_path, code):
    """The console line is '<what the OS said>: <path>', whatever wraps the OSError."""
    path = tmp_path / 'bags' / 'trial_0002.partial'
    plain = OSError(code, os.strerror(code))
    assert describe_os_error(plain, path) == f'{os.strerror(code)}: {path}'
    named = OSError(code, os.strerror(code), '/elsewhere/file')
    assert describe_os_error(named, path) == f'{os.strerror(code)}: /elsewhere/file'
    try:
        try:
            raise plain
        except OSError as exc:
            raise RuntimeError('the storage failed') from exc
    except RuntimeError as wrapped:
        assert describe_os_error(wrapped, path) == f'{os.strerror(code)}: {path}'


def test_private_outputs_give_one_mode_to_all_written_and_restore_the_umask(tmp_path):
    """Inside: umask 077; after, even on an error, folders 0750 and files 0600 (links skipped)."""
    import stat
    from gantry_common.files import DIR_MODE, FILE_MODE, private_outputs
    root = tmp_path / 'out'
    target_mode = stat.S_IMODE(tmp_path.stat().st_mode)
    old = os.umask(0)
    try:
        with pytest.raises(RuntimeError):
            with private_outputs(root, None):
                assert os.umask(0o077) == 0o077
                (root / 'sub').mkdir(parents=True)
                (root / 'sub' / 'figure.png').write_bytes(b'png')
                os.chmod(root / 'sub' / 'figure.png', 0o755)
                (root / 'link').symlink_to(tmp_path)
                raise RuntimeError('stopped')
        assert os.umask(0) == 0
    finally:
        os.umask(old)
    assert stat.S_IMODE(root.stat().st_mode) == DIR_MODE
    assert stat.S_IMODE((root / 'sub').stat().st_mode) == DIR_MODE
    assert stat.S_IMODE((root / 'sub' / 'figure.png').stat().st_mode) == FILE_MODE
    assert stat.S_IMODE(tmp_path.stat().st_mode) == target_mode  # a link's target: untouched


def test_private_outputs_leave_a_folder_that_is_not_theirs_alone(tmp_path):
    """A non-empty folder without the tool's marker (refused, or someone else's) is untouched."""
    import stat
    from gantry_common.files import private_outputs
    other = tmp_path / 'home'
    other.mkdir()
    (other / 'notes.txt').write_text('mine')
    os.chmod(other / 'notes.txt', 0o644)
    with private_outputs(other, markers=('summary.json',)):
        pass
    assert stat.S_IMODE((other / 'notes.txt').stat().st_mode) == 0o644
    (other / 'summary.json').write_text('{}')  # now a results folder: its modes are the rule
    with private_outputs(other, markers=('summary.json',)):
        pass
    assert stat.S_IMODE((other / 'notes.txt').stat().st_mode) == 0o600
