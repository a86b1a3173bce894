"""Atomic output: what a reader finds, and with which permissions."""

import os
import stat

import pytest

from mjftc.io import atomic_write_bytes, staged_dir


@pytest.fixture
def umask_027():
    old = os.umask(0o027)
    import importlib

    import mjftc.io

    importlib.reload(mjftc.io)  # the module reads the umask once
    yield mjftc.io
    os.umask(old)
    importlib.reload(mjftc.io)


def _mode(p):
    return stat.S_IMODE(os.stat(p).st_mode)


def test_atomic_files_and_staged_dirs_have_the_permissions_of_open_and_mkdir(tmp_path):
    """tempfile makes private files (0600) and directories (0700); results renamed from them
    must be as readable as files made by open() and mkdir() under the same umask."""
    umask = os.umask(0)
    os.umask(umask)
    atomic_write_bytes(tmp_path / "a.json", b"{}")
    with open(tmp_path / "b.json", "wb") as fh:
        fh.write(b"{}")
    assert _mode(tmp_path / "a.json") == _mode(tmp_path / "b.json") == 0o666 & ~umask
    with staged_dir(tmp_path / "run") as d:
        (d / "x.txt").write_text("1")
    (tmp_path / "plain").mkdir()
    assert _mode(tmp_path / "run") == _mode(tmp_path / "plain") == 0o777 & ~umask
    assert (tmp_path / "run" / "x.txt").read_text() == "1"


def test_permissions_follow_a_restrictive_umask(tmp_path, umask_027):
    umask_027.atomic_write_bytes(tmp_path / "a.bin", b"1")
    assert _mode(tmp_path / "a.bin") == 0o640
    with umask_027.staged_dir(tmp_path / "d"):
        pass
    assert _mode(tmp_path / "d") == 0o750
