"""Executors of campaign chunks: in this process, local worker processes, or a Dask cluster.

All expose ``imap_unordered(fn, tasks, key)``, which submits the first tasks at once and
returns an iterator of ``(key, result)`` as chunks finish (any order: the caller writes each
chunk to its own region and reduces in run order later, so completion order never reaches a
number; it may do other work before it asks for the first), and ``close(cancel)``.

Workers return plain numpy arrays; only the process that owns the store writes it, so Dask
workers need no access to the output directory.
"""

from __future__ import annotations

import os
import re
import signal
from collections.abc import Callable, Iterable

from ..errors import UsageError

__all__ = ["InProcessExecutor", "LocalExecutor", "DaskExecutor", "make_executor", "available_cores",
           "parse_scheduler_address"]

#: a Dask scheduler that does not answer within this time is reported unreachable (s)
CONNECT_TIMEOUT = 3.0


def available_cores() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def _init_worker(threads: int) -> None:
    # the parent handles Ctrl-C and shuts the pool down; workers must not die half-way
    # through a chunk on their own SIGINT
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    import numba

    numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))


def _bounded_imap(pool, fn: Callable, tasks: Iterable[tuple], key: Callable, limit: int):
    """An iterator of (key, result) of fn(*args) for every task as they finish, at most
    ``limit`` submitted to ``pool`` at a time (memory does not grow with the number of
    chunks); the first ones are submitted now."""
    from concurrent.futures import FIRST_COMPLETED, wait

    tasks = iter(tasks)
    inflight = {}

    def fill():
        for args in tasks:
            inflight[pool.submit(fn, *args)] = key(args)
            if len(inflight) >= limit:
                break

    def results():
        while inflight:
            done, _ = wait(list(inflight), return_when=FIRST_COMPLETED)
            for f in done:
                k = inflight.pop(f)
                yield k, f.result()
            fill()

    fill()
    return results()


class InProcessExecutor:
    """Chunks in threads of the calling process, one per core, each running the compiled
    kernel on one core (it releases the GIL). While one thread is in the kernel, the other
    thread's Python work (drawing the runs, the chunk's metrics) and the caller's writes use
    the second core, so the machine stays busy; with the kernel on both cores those parts
    ran alone. No process start-up, kernel-cache load or pickling: for a single machine this
    is the fast path (``--workers 1``, the default)."""

    def __init__(self, threads: int | None = None):
        from concurrent.futures import ThreadPoolExecutor

        self.threads = threads or available_cores()
        self.pool = ThreadPoolExecutor(self.threads, thread_name_prefix="mjftc-chunk",
                                       initializer=_one_numba_thread)
        self.description = f"in-process worker, {self.threads} chunk thread(s) x 1 thread"

    def imap_unordered(self, fn: Callable, tasks: Iterable[tuple], key: Callable):
        # one queued chunk per pool: memory bounded, no idle thread
        return _bounded_imap(self.pool, fn, tasks, key, self.threads + 1)

    def close(self, cancel: bool = False) -> None:
        # a running chunk cannot be interrupted inside the kernel; it finishes (a fraction
        # of a second) and is discarded, queued ones are cancelled
        self.pool.shutdown(wait=not cancel, cancel_futures=cancel)


def _one_numba_thread() -> None:
    import numba

    numba.set_num_threads(1)  # per thread: this chunk thread's parallel regions use 1 thread


class LocalExecutor:
    """``workers`` processes (spawn), each with max(1, cores // workers) numba threads."""

    def __init__(self, workers: int):
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        self.workers = int(workers)
        self.threads = max(1, available_cores() // self.workers)
        self.pool = ProcessPoolExecutor(self.workers, mp_context=mp.get_context("spawn"),
                                        initializer=_init_worker, initargs=(self.threads,))
        self.description = f"{self.workers} local worker(s) x {self.threads} thread(s)"

    def imap_unordered(self, fn: Callable, tasks: Iterable[tuple], key: Callable):
        return _bounded_imap(self.pool, fn, tasks, key, 2 * self.workers)

    def close(self, cancel: bool = False) -> None:
        if cancel:
            procs = list(getattr(self.pool, "_processes", {}).values())
            self.pool.shutdown(wait=False, cancel_futures=True)
            for p in procs:  # running chunks are not committed; stop them now
                if p.is_alive():
                    p.terminate()
            for p in procs:
                p.join(5)
        else:
            self.pool.shutdown(wait=True)


_ADDR = re.compile(r"^(?:(tcp|tls|inproc|ucx|ws|wss)://)?([A-Za-z0-9_.\-]+|\[[0-9A-Fa-f:]+\]):"
                   r"(\d{1,5})$")


def parse_scheduler_address(address: str) -> str:
    """Validate ``[protocol://]host:port``; returns the address with ``tcp://`` by default."""
    m = _ADDR.match(address.strip())
    if not m or not 0 < int(m.group(3)) < 65536:
        raise UsageError(f"scheduler={address!r}: malformed address; give host:port or "
                         "tcp://host:port, e.g. tcp://127.0.0.1:8786")
    proto = m.group(1) or "tcp"
    return f"{proto}://{m.group(2)}:{int(m.group(3))}"


class DaskExecutor:
    """Chunks as tasks on a running Dask scheduler (``dask scheduler`` + ``dask worker``)."""

    def __init__(self, address: str, timeout: float = CONNECT_TIMEOUT):
        addr = parse_scheduler_address(address)
        try:
            from dask.distributed import Client
        except ImportError:  # pragma: no cover
            raise UsageError(f"scheduler={address!r}: needs dask[distributed]; install "
                             "mjftc[cluster]") from None
        import logging

        for name in ("distributed", "distributed.client", "distributed.comm"):
            logging.getLogger(name).setLevel(logging.CRITICAL)
        try:
            self.client = Client(addr, timeout=timeout, set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise UsageError(f"scheduler={address}: unreachable ({type(exc).__name__} "
                             f"within {timeout:g} s); start one with 'dask scheduler' and "
                             "'dask worker ADDRESS', or check the address") from None
        except (ValueError, TypeError) as exc:
            raise UsageError(f"scheduler={address!r}: malformed address ({exc}); give "
                             "tcp://host:port") from None
        nw = len(self.client.scheduler_info().get("workers", {}))
        self.description = f"Dask scheduler {addr} ({nw} worker(s))"

    def imap_unordered(self, fn: Callable, tasks: Iterable[tuple], key: Callable):
        from dask.distributed import as_completed

        self._submitted = []
        keys = {}
        for args in tasks:
            f = self.client.submit(fn, *args, pure=False)
            keys[f.key] = key(args)
            self._submitted.append(f)

        def results():
            for f in as_completed(self._submitted, loop=self.client.loop):
                res, k = f.result(), keys[f.key]
                f.release()  # the worker may drop it: memory bounded by the chunks in flight
                yield k, res

        return results()

    def close(self, cancel: bool = False) -> None:
        try:
            if cancel and getattr(self, "_submitted", None):
                self.client.cancel(self._submitted)
        finally:
            self.client.close()


def make_executor(workers: int, scheduler: str | None):
    if scheduler:
        return DaskExecutor(scheduler)
    if workers == 1:
        return InProcessExecutor()
    return LocalExecutor(workers)
