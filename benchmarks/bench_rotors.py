"""Speed of the rotor vehicle's kernel, and the paper scenario's before/after. Not a test.

    python benchmarks/bench_rotors.py [--runs 10000] [--workers 1] [--repeats 1]
    python benchmarks/bench_rotors.py --paper-vs /path/to/other/checkout/src [--repeats 3]

1. ``mjftc montecarlo qdrone-rotors --runs N`` (10 s at 1 kHz, everything on: nonlinear
   body, motor lag, saturation, BMI088 sensors, mode 50 ms late) in a fresh subprocess: wall
   time incl. process start-up, the numba cache load, the zarr store and the summary (the
   kernel compiled first by a short simulate, not timed). Issue 11's target: N = 10^4 in at
   most 20 s on 2 cores. Also the kernel alone, in process, warm: CPU ns per run-step on
   one thread (NUMBA_NUM_THREADS=1 in a subprocess).
2. ``--paper-vs SRC``: the paper scenario's kernel (1024 runs, 10 s, in process, warm) in
   this checkout and in the one whose ``src`` is SRC (PYTHONPATH), each in its own
   subprocess, the median of ``--repeats``; and the SHA-256 of the generated kernel source of
   both (equal: the paper's compiled code is unchanged).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import json
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BIN = Path(sys.executable).parent / "mjftc"
HERE_SRC = Path(__file__).resolve().parents[1] / "src"

_KERNEL_ALONE = r"""
import json, time, numpy as np
from mjftc.api import prepare
from mjftc.sim.engine import simulate_problem
sc, pb = prepare({name!r})
simulate_problem(pb, seed=1, runs=2, engine="kernel", record_every=10)
best = 1e9
for _ in range({repeats}):
    c0 = time.process_time(); t0 = time.perf_counter()
    simulate_problem(pb, seed=1, runs={runs}, engine="kernel", record_every=10)
    best = min(best, time.perf_counter() - t0)
    cpu = time.process_time() - c0
print(json.dumps({{"wall_s": best, "cpu_ns_per_run_step": cpu / {runs} / pb.nsteps * 1e9}}))
"""

_SOURCE_HASH = r"""
import hashlib
from mjftc.api import prepare
from mjftc.sim.engine import structure
sc, pb = prepare("paper")
print(hashlib.sha256(structure(pb)[0].source.encode()).hexdigest())
"""


def _py(code: str, src: Path, threads: int | None = None) -> str:
    env = dict(os.environ, PYTHONPATH=str(src), PYTHONDONTWRITEBYTECODE="1",
               MJFTC_BACKGROUND_COMPILE="0")
    if threads is not None:
        env["NUMBA_NUM_THREADS"] = str(threads)
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, check=True)
    return out.stdout.strip().splitlines()[-1]


def montecarlo(N: int, workers: int) -> dict:
    tmp = Path(tempfile.mkdtemp(prefix="bench-rotors-"))
    try:
        env = dict(os.environ, MJFTC_BACKGROUND_COMPILE="0")
        subprocess.run([str(BIN), "simulate", "qdrone-rotors", "--out", str(tmp / "warm"),
                        "--horizon", "0.1"], env=dict(env, MJFTC_ENGINE="kernel"),
                       check=True, capture_output=True)
        ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        subprocess.run([str(BIN), "montecarlo", "qdrone-rotors", "--runs", str(N), "--out",
                        str(tmp / "mc"), "--workers", str(workers)], env=env, check=True,
                       capture_output=True)
        wall = time.perf_counter() - t0
        ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (ru1.ru_utime + ru1.ru_stime) - (ru0.ru_utime + ru0.ru_stime)
        summ = json.loads((tmp / "mc" / "summary.json").read_text())
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    rss = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    return {"N": N, "wall_s": wall, "cpu_s": cpu, "runs_per_s": N / wall, "peak_rss_MiB": rss,
            "summary_keys": sorted(summ)[:5]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=10_000)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--paper-vs", type=Path, default=None)
    a = ap.parse_args(argv)
    print(f"load average before: {os.getloadavg()}")
    if a.paper_vs is not None:
        for label, src in (("this checkout", HERE_SRC), (str(a.paper_vs), a.paper_vs)):
            h = _py(_SOURCE_HASH, src)
            walls = sorted(json.loads(_py(_KERNEL_ALONE.format(name="paper", runs=1024,
                                                               repeats=1), src))["wall_s"]
                           for _ in range(a.repeats))
            print(f"paper, 1024 runs x 10 s, {label}: median {walls[len(walls) // 2]:.3f} s "
                  f"(range {walls[0]:.3f}-{walls[-1]:.3f}), kernel source sha256 {h[:16]}")
        return 0
    one = json.loads(_py(_KERNEL_ALONE.format(name="qdrone-rotors", runs=256, repeats=2),
                         HERE_SRC, threads=1))
    print(f"qdrone-rotors kernel alone, one thread: {one['cpu_ns_per_run_step']:.0f} ns CPU "
          f"per run-step (256 runs x 10 s: {one['wall_s']:.2f} s)")
    for _ in range(a.repeats):
        r = montecarlo(a.runs, a.workers)
        print(f"mjftc montecarlo qdrone-rotors --runs {r['N']}: {r['wall_s']:.1f} s wall, "
              f"{r['cpu_s']:.1f} s CPU (wall on 2 idle cores >= {r['cpu_s'] / 2:.1f} s), "
              f"{r['runs_per_s']:.0f} runs/s, peak RSS {r['peak_rss_MiB']:.0f} MiB")
    print(f"load average after: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
