"""How close a 10^4-run campaign can come to issue 16's 5 s on this machine: its floor.

    python benchmarks/campaign_floor.py [--runs 10000] [--rounds 3]

Three measurements, alternated in rounds (this host's speed moves by 30-50 % within
minutes, so each round compares like with like), medians printed:

1. **start-up to the first kernel step**: a fresh process that imports the library, prepares
   the paper scenario and runs the specialised kernel on 2 runs (numba's import, its target
   registries loaded on the first cached call, the kernel loaded from the cache); wall from
   the process's spawn to that call's return. Beside it, the part no mjftc code can avoid:
   a process that only imports numpy, scipy.linalg and numba and loads numba's registries
   (what the first call of any cached numba function does).
2. **the kernel phase alone**: the campaign's work of the specialised kernel and nothing
   else, in this process (warm): chunks of 256 runs taken in turn by one thread per core,
   one numba thread each, as the campaign's chunk threads run them; no metrics, store,
   summary or figures.
3. **the command**: ``mjftc montecarlo paper --runs N`` in a fresh process (as
   bench_montecarlo.py).

floor = (1) + (2): the command's wall if everything else (metrics, store writes, summary,
figures, matplotlib's and zarr's imports) took no time at all. Beside it the CPU budget:
the command's CPU (its process and every descendant) over the cores is a wall no schedule
of that work can beat, and what the kernel's work leaves of 5 s x cores is what everything
else must fit in. Not a test.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import shutil  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import threading  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))
from _host import cpu  # noqa: E402

BIN = Path(sys.executable).parent / "mjftc"
CHUNK = 256

_FIRST = """
import os, time
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
import numpy as np
from mjftc.api import prepare
from mjftc.sim.engine import simulate_problem
_, pb = prepare("paper")
simulate_problem(pb, seed=1, runs=np.arange(2), record_every=10, engine="kernel",
                 specialize=True)
print(time.time())
"""

_NUMBA = """
import os, time
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
import numpy, scipy.linalg, numba
from numba.core.registry import cpu_target
cpu_target.target_context.refresh()
cpu_target.typing_context.refresh()
print(time.time())
"""


def _spawned(code: str) -> float:
    """Wall from spawning a fresh interpreter running ``code`` to the time it prints."""
    t0 = time.time()
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    return float(out.split()[-1]) - t0


def kernel_phase(pb, runs: int) -> float:
    """Wall of the campaign's kernel work alone: CHUNK-run chunks taken in turn by one
    thread per core, each with one numba thread."""
    import numba
    import numpy as np

    from mjftc.campaign.executors import available_cores
    from mjftc.sim.engine import simulate_problem

    bounds = [(lo, min(lo + CHUNK, runs)) for lo in range(0, runs, CHUNK)]
    lock = threading.Lock()
    todo = list(reversed(bounds))

    def work():
        numba.set_num_threads(1)
        while True:
            with lock:
                if not todo:
                    return
                lo, hi = todo.pop()
            simulate_problem(pb, seed=1, runs=np.arange(lo, hi), record_every=10,
                             engine="kernel", specialize=True)

    threads = [threading.Thread(target=work) for _ in range(available_cores())]
    t0 = time.perf_counter()
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    return time.perf_counter() - t0


def command(runs: int) -> tuple[float, float]:
    """Wall and CPU (user + system, the command's process and every descendant it and they
    waited for: the store's process, the painter and its children) of the command."""
    out = Path(tempfile.mkdtemp(prefix="floor_mc_")) / "mc"
    t0 = time.perf_counter()
    p = subprocess.Popen([str(BIN), "montecarlo", "paper", "--runs", str(runs), "--out",
                          str(out)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    err = p.stderr.read()
    _, status, ru = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t0
    p.returncode = os.waitstatus_to_exitcode(status)
    shutil.rmtree(out.parent, ignore_errors=True)
    if p.returncode:
        raise SystemExit(f"the command failed ({p.returncode}): {err.decode()[-2000:]}")
    return wall, ru.ru_utime + ru.ru_stime


def _cpu() -> float:
    """This process's CPU so far (every thread), s."""
    t = os.times()
    return t.user + t.system


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=10_000)
    ap.add_argument("--rounds", type=int, default=3)
    a = ap.parse_args()

    import numpy as np

    from mjftc.api import prepare
    from mjftc.campaign.executors import available_cores
    from mjftc.sim.engine import simulate_problem, structure
    from mjftc.sim.kernel.codegen import is_compiled

    _, pb = prepare("paper")
    if not is_compiled(structure(pb, specialize=True)[0]):
        print("the specialised kernel of the paper is not compiled yet: compiling it first "
              "(a minute), as a campaign's second run would find it", flush=True)
    simulate_problem(pb, seed=1, runs=np.arange(8), record_every=10, engine="kernel",
                     specialize=True)
    command(100)  # the command's own caches (metrics pass, bands) warm
    rows = []
    for r in range(a.rounds):
        row = {"numba": _spawned(_NUMBA), "first": _spawned(_FIRST)}
        c0 = _cpu()
        row["kernel"] = kernel_phase(pb, a.runs)
        row["kernel_cpu"] = _cpu() - c0
        row["command"], row["command_cpu"] = command(a.runs)
        row["else_cpu"] = row["command_cpu"] - row["kernel_cpu"]
        rows.append(row)
        print(f"round {r + 1}: numba floor {row['numba']:.3f} s, start-up to the first "
              f"kernel step {row['first']:.3f} s, kernel phase {row['kernel']:.3f} s, "
              f"command {row['command']:.3f} s ({row['command_cpu']:.2f} CPU-s; the kernel "
              f"phase {row['kernel_cpu']:.2f} CPU-s)", flush=True)
    med = {k: statistics.median(x[k] for x in rows) for k in rows[0]}
    floor = med["first"] + med["kernel"]
    steps = a.runs * pb.nsteps
    print(f"\nCPU {cpu()}, {os.cpu_count()} cores; {a.runs} runs of the paper "
          f"({steps:.3g} trajectory-steps); medians of {a.rounds} rounds")
    print("| part | wall [s] |\n|---|---|")
    print(f"| numpy + scipy.linalg + numba imported, numba's registries loaded "
          f"| {med['numba']:.2f} |")
    print(f"| start-up to the first kernel step (mjftc imported, the paper prepared, the "
          f"kernel loaded) | {med['first']:.2f} |")
    print(f"| the kernel phase alone (chunks of {CHUNK}, one thread per core) | "
          f"{med['kernel']:.2f} ({steps / med['kernel']:.3g} steps/s) |")
    print(f"| **floor** = start-up + kernel phase | **{floor:.2f}** |")
    print(f"| `mjftc montecarlo paper --runs {a.runs}` | {med['command']:.2f} "
          f"({steps / med['command']:.3g} steps/s) |")
    print(f"| the rest (metrics, store, summary, figures, their imports) | "
          f"{med['command'] - floor:.2f} |")
    ncpu = available_cores()
    print(f"\nissue 16's target: 5 s; the floor leaves {5.0 - floor:.2f} s for the rest")
    print(f"\nCPU budget ({ncpu} cores): the command used {med['command_cpu']:.2f} CPU-s, so no "
          f"schedule of that work ends before {med['command_cpu'] / ncpu:.2f} s; of it the "
          f"kernel's work {med['kernel_cpu']:.2f} CPU-s and everything else "
          f"{med['else_cpu']:.2f} CPU-s (the median of each round's difference). In 5 s "
          f"the {ncpu} cores give {5.0 * ncpu:.1f} CPU-s: everything else would have to fit in "
          f"{5.0 * ncpu - med['kernel_cpu']:.2f} CPU-s, on a schedule that never leaves a "
          "core idle (the start-up, about a core's, leaves the other mostly idle)")


if __name__ == "__main__":
    main()
