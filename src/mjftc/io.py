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

__all__ = ["atomic_write_text", "atomic_write_bytes", "staged_dir", "staging_dir",
           "read_input_text", "parse_input", "remove_stale", "nesting_depth",
           "MAX_INPUT_BYTES", "MAX_NESTING"]

_ATTEMPTS = 100  # random names tried before giving up (as tempfile does)
_O_FILE = os.O_RDWR | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0) \
    | getattr(os, "O_BINARY", 0)


def _names(parent: Path, prefix: str, suffix: str):
    """Temporary names ``PREFIX<pid>-<random>SUFFIX``: the process id says whose it is, so
    the next run can tell one left by a killed process (:func:`remove_stale`)."""
    for _ in range(_ATTEMPTS):
        yield Path(parent) / f"{prefix}{os.getpid()}-{secrets.token_hex(6)}{suffix}"
    raise FileExistsError(f"no unused temporary name {prefix}*{suffix} in {parent}")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True  # another user's process (or not a pid): not ours to remove
    return not _zombie(pid)


def _zombie(pid: int) -> bool:
    """Whether ``pid`` has exited but is not yet reaped (Linux): it writes nothing any
    more. A campaign's painter process (mjftc.report.painter) killed with its parent is
    one until init reaps it, which some inits do late or never."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    fields = stat.rsplit(")", 1)[-1].split()  # after "pid (comm)", comm may hold spaces
    return bool(fields) and fields[0] == "Z"


#: a temporary name without a process id (written before they carried one) is stale once
#: older than this (s)
LEGACY_STALE = 600.0


def remove_stale(parent: Path, prefix: str, suffix: str) -> list[Path]:
    """Remove the temporary files and directories ``PREFIX*SUFFIX`` in ``parent`` left by a
    process that no longer runs (a SIGKILL, a power cut); returns what was removed."""
    import time

    gone = []
    try:
        entries = list(os.scandir(parent))
    except OSError:
        return gone
    for e in entries:
        if not (e.name.startswith(prefix) and e.name.endswith(suffix)):
            continue
        mid = e.name[len(prefix):len(e.name) - len(suffix)]
        pid, sep, token = mid.partition("-")
        if sep and pid.isdigit():
            stale = int(pid) != os.getpid() and not _alive(int(pid))
        else:
            try:
                stale = time.time() - e.stat(follow_symlinks=False).st_mtime > LEGACY_STALE
            except OSError:
                continue
        if not stale:
            continue
        path = Path(e.path)
        if e.is_dir(follow_symlinks=False):
            shutil.rmtree(path, ignore_errors=True)
        else:
            with contextlib.suppress(OSError):
                path.unlink()
        gone.append(path)
    return gone


def staging_dir(out: Path) -> Path:
    """A new empty directory beside ``out``, to be renamed onto it, with the permissions
    of a directory made by mkdir (the umask applies). Staging directories of ``out`` left
    by a killed run are removed first."""
    remove_stale(out.parent, f".{out.name}.", ".staging")
    for tmp in _names(out.parent, f".{out.name}.", ".staging"):
        try:
            os.mkdir(tmp, 0o777)
        except FileExistsError:
            continue
        return tmp


def _temp_file(path: Path) -> tuple[int, Path]:
    """A new file beside ``path``, open for writing, with the permissions open() gives
    (temporary files of ``path`` left by a killed process removed first)."""
    remove_stale(path.parent, f".{path.name}.", ".tmp")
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


# ------------------------------------------------------------------------- reading input
#: the largest input file read (a scenario or a gains file is a few kB; /dev/zero is not)
MAX_INPUT_BYTES = 4 * 2**20
#: the deepest nesting of arrays and tables accepted in an input document (a scenario
#: needs 4: plant.A is a list of matrices of rows)
MAX_NESTING = 16


def read_input_text(path: Path, what: str, error: type[Exception],
                    limit: int = MAX_INPUT_BYTES) -> str:
    """The text of an input file, read as UTF-8, at most ``limit`` bytes.

    ``error`` (a ScenarioError, GainsError, ...) with a one-line message for a file that
    is larger (read no further than the limit: ``/dev/zero`` ends here), not UTF-8, or
    cannot be read. ``FileNotFoundError`` is left to the caller (its message says how to
    make the file)."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            data = fh.read(limit + 1)
    except FileNotFoundError:
        raise
    except OSError as exc:
        raise error(f"{what} {str(path)!r} cannot be read ({exc.strerror or exc})") from None
    if len(data) > limit:
        raise error(f"{what} {str(path)!r} is larger than {limit} bytes (the input limit); "
                    f"give the {what} itself, not a data file or a device")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{what} {str(path)!r} is not UTF-8 text (byte {exc.start}: "
                    f"{data[exc.start:exc.start + 1]!r}); save it as UTF-8 text") from None


def nesting_depth(obj, limit: int = MAX_NESTING) -> int:
    """Depth of nested lists/dicts in ``obj`` (iterative: no RecursionError), stopping once
    past ``limit``."""
    stack = [(obj, 0)]
    deepest = 0
    while stack:
        x, d = stack.pop()
        if isinstance(x, (list, tuple, dict)):
            d += 1
            deepest = max(deepest, d)
            if deepest > limit:
                return deepest
            stack.extend((v, d) for v in (x.values() if isinstance(x, dict) else x))
    return deepest


def parse_input(text: str, parse, path: Path, what: str, error: type[Exception],
                syntax: tuple[type[Exception], ...], fmt: str, limit: int = MAX_NESTING):
    """``parse(text)`` (a ``fmt`` document); its syntax errors (``syntax``) and a nesting
    deeper than ``limit`` (also where the parser itself would recurse too deep) as
    ``error``."""
    too_deep = object()
    try:
        data = parse(text)
    except RecursionError:
        data = too_deep
    except syntax as exc:
        raise error(f"{what} {str(path)!r}: invalid {fmt} ({exc}); check the syntax there") \
            from None
    if data is too_deep or nesting_depth(data, limit) > limit:
        raise error(f"{what} {str(path)!r}: arrays or tables nested deeper than {limit} "
                    f"levels (the input limit); no {what} needs more")
    return data
