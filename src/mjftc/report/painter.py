"""A second process that draws figures while this one does the rest (Linux).

matplotlib holds the GIL while it draws, so figures drawn in threads take turns on one
core; the end of a campaign is four figures (about 0.25 s each on a 2-core VM) while the
other core idles. :class:`Painter` forks one process for some of them; a campaign runs two
(one makes its store, one draws), and a painter with a single thread can run a job in a
process forked from itself (:func:`in_child`), beside its next jobs.

It is forked when it is made, and it must be made while the process has a single thread
(:func:`start` checks): a fork copies every lock as it is, and one held by another thread
would stay held in the child. It then takes jobs ``(function, args)`` from a pipe, one
after another, and sends each result (or the exception's text) back. It never outlives
its parent: it holds no end of the job pipe's writing side, so it reads end-of-file and
exits as soon as the parent closes it or dies (killed included; a later painter closes
its copy of an earlier one's ends at its start, so each job pipe has one writer); it
ignores Ctrl-C (the
parent's to handle) and writes to no stream of the parent's (its stdout and stderr are
/dev/null, so a caller waiting for the parent's output to close does not wait for it).
"""

from __future__ import annotations

import os
import sys
import threading
import weakref
from collections.abc import Callable

__all__ = ["Painter", "start"]


def start() -> Painter | None:
    """A running :class:`Painter`, or None where it cannot be forked safely: not Linux,
    more than one thread in this process, or MJFTC_FIGURE_PROCESS=0."""
    if (os.environ.get("MJFTC_FIGURE_PROCESS", "1") == "0"
            or not sys.platform.startswith("linux") or threading.active_count() != 1):
        return None
    try:
        return Painter()
    except OSError:  # no process to be had: the caller draws everything itself
        return None


class Painter:
    """One forked process running the jobs it is sent (module docstring)."""

    def __init__(self):
        import multiprocessing

        ctx = multiprocessing.get_context("fork")
        jobs_r, self._jobs = ctx.Pipe(duplex=False)
        self._results, res_w = ctx.Pipe(duplex=False)
        # this process's ends of the painters already running: closed in the new one, so
        # that each painter's job pipe has one writer, this process (end-of-file when it
        # goes)
        others = [c for p in _LIVE for c in (p._jobs, p._results)]
        self._proc = ctx.Process(target=_serve, args=(jobs_r, self._jobs, self._results,
                                                      res_w, others),
                                 name="mjftc-painter", daemon=True)
        self._proc.start()
        jobs_r.close()
        res_w.close()
        self._sent = 0
        self._done: dict[int, tuple[bool, object]] = {}
        _LIVE.add(self)

    def submit(self, fn, *args) -> int:
        """Send job ``fn(*args)`` (both picklable); returns its number (0, 1, ...)."""
        self._jobs.send((fn, args))
        self._sent += 1
        return self._sent - 1

    def result(self, job: int, timeout: float):
        """Job ``job``'s result (the jobs run in the order sent; a later job's result can
        be asked for first). Raises the job's exception (or a RuntimeError with its text
        when it does not pickle), TimeoutError, or EOFError if the process is gone."""
        import time

        end = time.monotonic() + timeout
        while job not in self._done:
            left = end - time.monotonic()
            if left <= 0 or not self._results.poll(left):
                raise TimeoutError(f"the painter sent nothing within {timeout:g} s")
            k, ok, value = self._results.recv()
            self._done[k] = (ok, value)
        ok, value = self._done.pop(job)
        if not ok:
            raise value
        return value

    def close(self) -> None:
        """End the process: it reads end-of-file once its job is done; one still busy
        after a second is terminated."""
        _LIVE.discard(self)
        try:
            self._jobs.close()
            self._results.close()
        finally:
            self._proc.join(1.0)
            if self._proc.is_alive():
                self._proc.terminate()
                self._proc.join(1.0)


def _raise(exc: BaseException):
    raise exc


#: the painters of this process not closed yet
_LIVE: weakref.WeakSet = weakref.WeakSet()


def in_child(fn, *args) -> Callable[[], object]:
    """In a painter: run ``fn(*args)`` in a process forked from this one (beside the
    painter's next jobs) and return a function that waits for its result and returns it
    (raises its exception, or RuntimeError if the child died). Where this process has
    more than one thread (a fork would copy their locks as they are), ``fn`` runs here,
    now. The child keeps only its result pipe open and writes to nothing else; it ends
    when the result is read, or when this process goes (its pipe breaks)."""
    import pickle

    if threading.active_count() != 1:
        try:
            value = fn(*args)
        except Exception as exc:  # noqa: BLE001 - raised when asked for, as in a child
            err = exc
            return lambda: _raise(err)
        return lambda: value
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:  # pragma: no cover - in the child
        code = 1
        try:
            os.closerange(3, w)
            os.closerange(w + 1, 1 << 16)
            try:
                out = (True, fn(*args))
            except Exception as exc:  # noqa: BLE001 - its text, for the caller to raise
                out = (False, f"{type(exc).__name__}: {exc}")
            with os.fdopen(w, "wb") as f:
                pickle.dump(out, f)
            code = 0
        finally:
            os._exit(code)
    os.close(w)

    def wait():
        try:
            with os.fdopen(r, "rb") as f:
                data = f.read()
        finally:
            os.waitpid(pid, 0)
        try:
            ok, value = pickle.loads(data)
        except Exception:  # noqa: BLE001 - nothing or a part of it: the child died
            raise RuntimeError("the painter's child process died before its result") from None
        if not ok:
            raise RuntimeError(value)
        return value

    return wait


def _serve(jobs_r, jobs_w, res_r, res_w, others=()) -> None:  # pragma: no cover - child
    import signal

    jobs_w.close()  # so that the parent's end is the last: end-of-file when it goes
    res_r.close()
    for c in others:  # the parent's ends of its other painters
        c.close()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    null = os.open(os.devnull, os.O_RDWR)
    os.dup2(null, 1)
    os.dup2(null, 2)
    import pickle

    job = 0
    while True:
        try:
            fn, args = jobs_r.recv()
        except (EOFError, OSError):
            return
        except Exception as exc:  # noqa: BLE001 - a job that does not unpickle here
            fn, args = _raise, (RuntimeError(f"the job did not unpickle: {exc}"),)
        try:
            out = (job, True, fn(*args))
        except Exception as exc:  # noqa: BLE001 - reported to the parent, which goes on
            try:
                pickle.loads(pickle.dumps(exc))
                out = (job, False, exc)
            except Exception:  # noqa: BLE001 - its text, then
                out = (job, False, RuntimeError(f"{type(exc).__name__}: {exc}"))
        try:
            res_w.send(out)
        except (BrokenPipeError, OSError):
            return
        job += 1
