"""Atomic file output: a failed command leaves no half-written result behind."""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from pathlib import Path

__all__ = ["atomic_write_text", "atomic_write_bytes", "staged_dir", "staging_dir"]

# the process's umask, read once (os.umask can only be read by setting it)
_UMASK = os.umask(0o22)
os.umask(_UMASK)


def staging_dir(out: Path) -> Path:
    """A new empty directory beside ``out``, to be renamed onto it, with the permissions
    of a directory made by mkdir (tempfile's are private, 0700, which the rename would
    carry over to the user's result)."""
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".staging", dir=out.parent))
    os.chmod(tmp, 0o777 & ~_UMASK)
    return tmp


def atomic_write_bytes(path: Path, data: bytes, durable: bool = True) -> None:
    """Write ``data`` to a temporary file beside ``path``, fsync, then rename over it.

    ``durable=False`` skips the fsync: still atomic for readers and against a killed
    process, but not against power loss. For files derived from others on disk (a
    campaign's summary and figures, recomputed by ``--resume``): their fsync flushed the
    whole store first, 0.6 s at 10^4 runs (measured)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.chmod(tmp, 0o666 & ~_UMASK)  # as open() would create it, not tempfile's 0600
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            if durable:
                os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def atomic_write_text(path: Path, text: str, durable: bool = True) -> None:
    atomic_write_bytes(path, text.encode(), durable)


@contextlib.contextmanager
def staged_dir(out: Path):
    """Yield a temporary directory beside ``out``; on success its files replace ``out``'s.

    On an exception the staging directory is removed and ``out`` is untouched (or absent).
    Use ``keep_on_error`` semantics by catching inside the block and re-raising after the
    partial results are written.
    """
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = staging_dir(out)
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if not out.exists():
        os.replace(tmp, out)
        return
    for src in sorted(tmp.rglob("*")):
        dst = out / src.relative_to(tmp)
        if src.is_dir():
            dst.mkdir(parents=True, exist_ok=True)
        else:
            dst.parent.mkdir(parents=True, exist_ok=True)
            os.replace(src, dst)
    shutil.rmtree(tmp, ignore_errors=True)
