"""The command line (``mjftc``): :mod:`.app` builds it from one module per command.

Before anything imports numpy, the command line asks for one BLAS thread (an explicit
setting by the user wins; honoured only if numpy is not imported yet). The library itself
never does: threads are the CLI's to set. mjftc's matrices are tiny (expm of 9 x 9,
Kronecker operators of a few hundred), so BLAS threads only cost: after any call, OpenBLAS's
idle thread spins on a core for a long time and takes it from the simulation kernel's
threads (measured with perf: 42 % of all CPU samples in blas_thread_server during single
runs, and the batch kernel's median 1.39 s -> 1.20 s for 2048 runs when it is off).
The cyclic garbage collector is off while the commands are imported, and what they
imported is frozen (below).
"""

import gc as _gc
import os as _os
import sys as _sys

if "numpy" not in _sys.modules:
    _os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

# The commands' imports (numpy, scipy, typer, pydantic, ...) create a few hundred thousand
# objects that live as long as the process, and next to no garbage: the cyclic collector is
# off while they are imported, and they are frozen after (gc.freeze: no later collection
# walks them); collecting them took 0.09 CPU-s of a 1.0 CPU-s import, measured.
_collecting = _gc.isenabled()
_gc.disable()
try:
    from .app import app, main  # noqa: E402
finally:
    _gc.freeze()
    if _collecting:
        _gc.enable()

__all__ = ["app", "main"]
