"""Atomic file output: a failed command leaves no half-written result behind.

Temporary files and directories are made with ``os.open(..., 0o666)`` and
``os.mkdir(..., 0o777)`` under a random name, so the kernel applies the process's umask (and
a directory's default ACL) exactly as for ``open`` and ``mkdir``: the results get the
permissions the user expects without the library reading or setting the umask
(``tempfile``'s are private, 0600 and 0700, which the rename would carry over).
"""

from __future__ import annotations

import contextlib
import os
import secrets
import shutil
from pathlib import Path

__all__ = ["atomic_write_text", "atomic_write_bytes", "staged_dir", "staging_dir"]

_ATTEMPTS = 100  # random names tried before giving up (as tempfile does)
_O_FILE = os.O_RDWR | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0) \
    | getattr(os, "O_BINARY", 0)


def _names(parent: Path, prefix: str, suffix: str):
    for _ in range(_ATTEMPTS):
        yield Path(parent) / f"{prefix}{secrets.token_hex(6)}{suffix}"
    raise FileExistsError(f"no unused temporary name {prefix}*{suffix} in {parent}")


def staging_dir(out: Path) -> Path:
    """A new empty directory beside ``out``, to be renamed onto it, with the permissions
    of a directory made by mkdir (the umask applies)."""
    for tmp in _names(out.parent, f".{out.name}.", ".staging"):
        try:
            os.mkdir(tmp, 0o777)
        except FileExistsError:
            continue
        return tmp


def _temp_file(path: Path) -> tuple[int, Path]:
    """A new file beside ``path``, open for writing, with the permissions open() gives."""
    for tmp in _names(path.parent, f".{path.name}.", ".tmp"):
        try:
            return os.open(tmp, _O_FILE, 0o666), tmp
        except FileExistsError:
            continue


def atomic_write_bytes(path: Path, data: bytes, durable: bool = True) -> None:
    """Write ``data`` to a temporary file beside ``path``, fsync, then rename over it.

    ``durable=False`` skips the fsync: still atomic for readers and against a killed
    process, but not against power loss. For files derived from others on disk (a
    campaign's summary and figures, recomputed by ``--resume``): their fsync flushed the
    whole store first, 0.6 s at 10^4 runs (measured)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = _temp_file(path)
    try:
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
