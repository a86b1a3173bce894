"""Compiling a new structure's kernel in a background process, off the user's critical path.

The first run of a structure the machine has not compiled is served by the numpy reference
loop (:func:`mjftc.sim.engine.choose_engine`); meanwhile a detached process compiles the
kernel into the cache, so the next command (or the next call in this process) finds it.

- One compile per structure at a time: a lock file ``.compiling-<key>`` is created with
  ``O_EXCL`` beside the kernels and removed by the compiling process when it ends; a lock
  older than :data:`STALE_S` (a killed compile) is taken over.
- The compiling process gets the problem pickled in a private temporary file, runs it
  once with ``engine="kernel"`` (which compiles and caches; the general kernel, or the
  specialised one a campaign asked for), and deletes the file.
  It runs with one BLAS thread, at the lowest scheduling priority (:func:`lowest_priority`,
  ``nice 19``, and the same for its session's scheduling group on Linux) so the user's
  foreground work keeps the cores, and never starts another background compile.
- ``MJFTC_BACKGROUND_COMPILE=0`` turns it off (the test suite does: tests compile what they
  need in the foreground, and leave no process behind).
"""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
import tempfile
import time
from pathlib import Path

__all__ = ["compile_in_background", "background_enabled", "lock_path", "lowest_priority",
           "wait_for", "STALE_S"]

#: a lock older than this (s) belongs to a compile that was killed
STALE_S = 900.0
_STARTED: set[str] = set()
_IN_BACKGROUND = False


def background_enabled() -> bool:
    return os.environ.get("MJFTC_BACKGROUND_COMPILE", "1") not in ("0", "")


def lowest_priority() -> None:
    """Lower the calling process to the lowest priority: ``nice 19``, and on Linux also its
    session's scheduling group (``/proc/self/autogroup``, where the kernel has autogroups).

    Why both: the compile runs in a session of its own (``start_new_session``, so a Ctrl-C
    in the user's terminal does not kill it), and with autogroups (the default of most
    distributions) each session is one scheduling entity weighted by the group's nice, not
    the process's. ``nice 19`` alone then left the compile half the machine: with one
    background compile beside a newcomer's ``reproduce`` the comparison's 14 simulations took
    24.1 s instead of 14.7 s (docs/PERFORMANCE.md, twelfth session). The compiling process
    calls it first thing (:func:`_main`), in its new session; not a ``preexec_fn``, which is
    unsafe when the parent has threads (a campaign's, when it starts the specialised
    kernel's compile). Only a session leader touches its group: run in the caller's session
    (a test that runs the process's entry point directly) it would lower the caller's whole
    session. Errors are ignored (no autogroups: the process's nice is what counts)."""
    os.nice(19)
    if os.getsid(0) != os.getpid():
        return  # not its own session: the group is the caller's, left alone
    try:
        with open("/proc/self/autogroup", "w") as fh:
            fh.write("19")
    except OSError:
        pass


def lock_path(st) -> Path:
    from .codegen import kernel_cache_dir

    return kernel_cache_dir() / f".compiling-{st.key}"


def _take_lock(path: Path) -> bool:
    path.parent.mkdir(parents=True, exist_ok=True)
    for _ in range(2):
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            try:
                if time.time() - path.stat().st_mtime < STALE_S:
                    return False
                path.unlink()
            except FileNotFoundError:
                pass
            continue
        os.close(fd)
        return True
    return False


def compile_in_background(problem, st, *, force: bool = False):
    """Start compiling the kernel of structure ``st`` (of ``problem``) in a detached
    process, unless one is running or it is disabled (``force``: even then); the process
    (a :class:`subprocess.Popen`) if one was started, else None."""
    if (not force and not background_enabled()) or st.key in _STARTED:
        return None
    try:
        lock = lock_path(st)
        if not _take_lock(lock):
            return None
    except OSError:  # an unwritable cache: the foreground compiles when it must
        return None
    _STARTED.add(st.key)
    try:
        fd, job = tempfile.mkstemp(prefix="mjftc-compile-", suffix=".pkl")
        with os.fdopen(fd, "wb") as fh:
            pickle.dump({"problem": problem, "lock": str(lock),
                         "specialize": bool(st.specialized)}, fh)
        env = dict(os.environ, OPENBLAS_NUM_THREADS="1", MJFTC_BACKGROUND_COMPILE="0")
        return subprocess.Popen(
            [sys.executable, "-m", "mjftc.sim.kernel.background", job],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            start_new_session=True, close_fds=True, env=env)
    except Exception:
        lock.unlink(missing_ok=True)
        return None


def wait_for(st, poll: float = 0.25) -> bool:
    """If a background compile of ``st`` is running (a fresh lock), wait until it ends:
    a foreground that needs the kernel (a campaign right after a first ``simulate``) then
    loads it instead of compiling it a second time beside it. True if it waited."""
    if _IN_BACKGROUND:  # the compiling process itself holds the lock
        return False
    lock = lock_path(st)
    waited = False
    while True:
        try:
            age = time.time() - lock.stat().st_mtime
        except (FileNotFoundError, OSError):
            return waited
        if age >= STALE_S:
            return waited
        waited = True
        time.sleep(poll)


def _main(job: str) -> int:
    """The background process: compile the pickled problem's kernel, then clean up."""
    global _IN_BACKGROUND
    _IN_BACKGROUND = True
    lowest_priority()
    lock = None
    try:
        with open(job, "rb") as fh:
            spec = pickle.load(fh)
        lock = Path(spec["lock"])
        from ..engine import simulate_problem

        pb = spec["problem"]
        simulate_problem(pb, seed=0, runs=1, engine="kernel",
                         specialize=spec.get("specialize", False))
        return 0
    finally:
        Path(job).unlink(missing_ok=True)
        if lock is not None:
            lock.unlink(missing_ok=True)


if __name__ == "__main__":
    # run as a script this file is the module __main__; the engine imports it as
    # mjftc.sim.kernel.background, so the flag that keeps wait_for from waiting for this
    # process's own lock must be set on that module
    from mjftc.sim.kernel import background as _module

    sys.exit(_module._main(sys.argv[1]))
