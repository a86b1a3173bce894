"""Atomic output: what a reader finds, and with which permissions."""

import os
import stat
import time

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


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="zombies are read from /proc")
def test_a_dead_but_unreaped_writer_leaves_stale_files(tmp_path):
    """A staging directory whose process has exited but is not yet reaped (a zombie: a
    killed campaign's painter waits for init to reap it) is stale and removed; one of a
    running process is kept."""
    from mjftc.io import remove_stale

    pid = os.fork()
    if pid == 0:  # the child exits at once; not waited for until the end: a zombie
        os._exit(0)
    try:
        for _ in range(200):
            if open(f"/proc/{pid}/stat").read().rsplit(")", 1)[-1].split()[0] == "Z":
                break
            time.sleep(0.01)
        dead = tmp_path / f".mc.{pid}-abc.staging"
        live = tmp_path / f".mc.{os.getppid()}-abc.staging"
        dead.mkdir()
        live.mkdir()
        assert remove_stale(tmp_path, ".mc.", ".staging") == [dead]
        assert live.exists() and not dead.exists()
    finally:
        os.waitpid(pid, 0)
