"""The kernel's blocks run while the calling thread is still drawing the later runs.

A batch's draws (each run's generator, initial mode, perturbations and mode path:
:meth:`mjftc.scenario.assemble.Problem.draw_run`) are Python, about 40 us a run, on one
core; the kernel then runs the blocks on every core. For the paper's 1024 runs that was
0.041 s of 0.362 s with the second core idle (docs/PERFORMANCE.md, fifteenth session).
:func:`run_segments` takes the draws as an iterator of *segments*: consecutive blocks
whose inputs are complete, each with the kernel's argument tuple that holds their mode
paths. The other threads start on the first segment's blocks as soon as it is drawn; the
calling thread draws the rest, then takes blocks too.

A block reads only its own runs' inputs and writes only its own lanes of the outputs
(:func:`.lanes.run_blocks`), and each segment's arguments hold all of its runs' inputs, so
every block computes the same bits as in one call with all the draws made first.
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Callable, Iterable

import numba

#: the interpreter's switch interval while the calling thread draws (s)
SWITCH_INTERVAL = 2e-4


def run_segments(block: Callable, segments: Iterable[tuple[int, int, tuple]],
                 nblocks: int) -> None:
    """``block(b, *args)`` for every block ``b`` of every segment ``(b0, b1, args)``
    (blocks ``b0 <= b < b1``; the segments in order, together the ``nblocks`` blocks once
    each), on as many threads as numba's thread count of the calling thread (at most
    ``nblocks``); the calling thread produces the segments (the iterator's work: the
    draws) and then takes blocks too. :func:`.lanes.run_blocks` is the batch as one
    segment.

    An exception in a block or in the iterator stops the other threads after their
    current block and is re-raised here once they have stopped."""
    it = iter(segments)
    nt = min(numba.get_num_threads(), nblocks)
    if nt <= 1:
        for b0, b1, args in it:
            for b in range(b0, b1):
                block(b, *args)
        return
    ready: list[tuple[int, int, tuple]] = []  # the segments drawn so far
    state = {"next": 0, "seg": 0, "done": False}
    errors: list[BaseException] = []
    cond = threading.Condition()

    def take():
        # the next block and its arguments, waiting for the draws; None when none is left
        with cond:
            while True:
                if errors:
                    return None
                while state["seg"] < len(ready) and state["next"] >= ready[state["seg"]][1]:
                    state["seg"] += 1
                if state["seg"] < len(ready):
                    b = state["next"]
                    state["next"] = b + 1
                    return b, ready[state["seg"]][2]
                if state["done"]:
                    return None
                cond.wait()

    def work():
        try:
            while (got := take()) is not None:
                block(got[0], *got[1])
        except BaseException as exc:  # noqa: BLE001 - re-raised in the calling thread
            with cond:
                errors.append(exc)
                cond.notify_all()

    threads: list[threading.Thread] = []
    _short_switches(True)
    try:
        for seg in it:
            with cond:
                ready.append(seg)
                cond.notify_all()
            if not threads:
                threads = [threading.Thread(target=work, name=f"mjftc-block-{i}",
                                            daemon=True) for i in range(nt - 1)]
                for th in threads:
                    th.start()
            if errors:
                break
    except BaseException as exc:  # noqa: BLE001 - the draws failed: stop the blocks
        with cond:
            errors.append(exc)
            cond.notify_all()
    finally:
        _short_switches(False)
    with cond:
        state["done"] = True
        cond.notify_all()
    work()  # the calling thread takes the blocks left
    for th in threads:
        th.join()
    if errors:
        raise errors[0]


_SWITCH = {"active": 0, "before": None}
_SWITCH_LOCK = threading.Lock()


def _short_switches(on: bool) -> None:
    """The switch interval at most :data:`SWITCH_INTERVAL` while any thread of the process
    is inside :func:`run_segments` drawing (several can be: a Dask worker's threads), and
    back to what it was when the last one leaves: counted under a lock, so one caller's
    exit never restores the interval under another, nor leaves it short."""
    with _SWITCH_LOCK:
        if on:
            if _SWITCH["active"] == 0:
                _SWITCH["before"] = sys.getswitchinterval()
                sys.setswitchinterval(min(_SWITCH["before"], SWITCH_INTERVAL))
            _SWITCH["active"] += 1
        else:
            _SWITCH["active"] -= 1
            if _SWITCH["active"] == 0:
                sys.setswitchinterval(_SWITCH["before"])
