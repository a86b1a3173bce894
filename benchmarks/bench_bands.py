"""The percentile bands of a campaign's series: numpy's partition (what
``statistics._percentile_bands`` did) against :mod:`mjftc.analysis.order_stats`, side by
side in one process, on (1001 times, 10^4 runs) float64 arrays.

    python benchmarks/bench_bands.py [--repeats 5] [--store DIR] [--load]

Series: "campaign-like" (near-identical runs: the runs that have not left their first mode
share one value exactly, a fraction exp(-t / 0.3) of them; the others drift apart as random
walks), the same about an attitude set-point, independent random walks, and with
``--store DIR`` the four series of a campaign store (``mjftc montecarlo paper --runs 10000
--out DIR``: ||e|| and the attitude axes, as the summary computes them). Per series: medians
over the repeats of the CPU time of the calling thread (thread_time) and wall time, both
methods interleaved; the bits compared; the rows the kernel did again (a bracket missed) or
left to numpy. ``--load``: the kernel's compile time (an empty NUMBA_CACHE_DIR) and its
cache-load time, each in a new process, numba already initialised there (as in a campaign,
whose kernel has loaded) and not. Not a test.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _host import cpu as cpu_model  # noqa: E402 - benchmarks/, run as a script

Q = [5, 50, 95]




def _campaign_like(rng, T: int, R: int, base: np.ndarray, scale: float) -> np.ndarray:
    t = np.linspace(0.0, 1.0, T)[:, None]
    left = t > rng.exponential(0.3, R)[None, :]  # the runs that have left their first mode
    walk = np.cumsum(rng.standard_normal((T, R)), axis=0) * scale
    return np.where(left, base[:, None] + walk, base[:, None])


def _series(args, rng) -> dict[str, np.ndarray]:
    T, R = args.times, args.runs
    t = np.linspace(0.0, 1.0, T)
    out = {
        "campaign-like ||e||": _campaign_like(rng, T, R, 0.12 + 0.05 * np.sin(6 * t), 3e-6),
        "campaign-like attitude": _campaign_like(rng, T, R, -0.0025 * np.cos(3 * t), 1e-7),
        "random walks": np.cumsum(rng.standard_normal((T, R)), axis=0),
    }
    if args.store:
        from mjftc.campaign import storage as st

        led = st.open_ledger(args.store)
        grp = st.ChunkFiles(args.store, led.layout, mode="r")
        ex = np.asarray(grp["state_error_norm"][...])
        eg = np.asarray(grp["fault_error_norm"][...])
        with np.errstate(invalid="ignore"):
            out["store ||e||"] = np.ascontiguousarray(np.sqrt(ex * ex + eg * eg).T)
        att = np.asarray(grp["attitude"][...])
        for j, ax in enumerate(led.layout.axes):
            out[f"store attitude.{ax}"] = np.ascontiguousarray(att[:, :, j].T)
    return out


def _numpy(a: np.ndarray) -> np.ndarray:
    return np.percentile(a, Q, axis=1, overwrite_input=True).T


def _same_bits(x: np.ndarray, y: np.ndarray) -> bool:
    x, y = np.ascontiguousarray(x), np.ascontiguousarray(y)
    return x.shape == y.shape and np.array_equal(x.view(np.uint64), y.view(np.uint64))


def _load_times() -> None:
    """Compile and cache-load times of the kernel, each in a new process."""
    code = ("import time, sys\n"
            "t0 = time.perf_counter()\n"
            "import numba\n"
            "if sys.argv[1] == 'warm':\n"
            "    numba.njit(lambda x: x + 1)(1)  # numba's first compile: its own set-up\n"
            "t1 = time.perf_counter()\n"
            "from mjftc.analysis import order_stats\n"
            "order_stats.preload()\n"
            "t2 = time.perf_counter()\n"
            "print(f'{t1 - t0:.3f} {t2 - t1:.3f}')\n")
    env = dict(os.environ)
    with tempfile.TemporaryDirectory() as d:
        env["NUMBA_CACHE_DIR"] = d
        for what in ["compile", "cache load", "cache load"]:
            for mode in (["warm"] if what == "compile" else ["warm", "cold"]):
                r = subprocess.run([sys.executable, "-c", code, mode], env=env, check=True,
                                   capture_output=True, text=True)
                setup, load = (float(x) for x in r.stdout.split())
                note = ("numba set up before" if mode == "warm" else
                        f"numba imported and set up first: {setup:.2f} s more")
                print(f"  {what:10s} {load:.3f} s  ({note})")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--times", type=int, default=1001)
    ap.add_argument("--runs", type=int, default=10000)
    ap.add_argument("--store", type=Path, default=None)
    ap.add_argument("--load", action="store_true")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    from mjftc.analysis import order_stats as ost

    ost.preload()
    print(f"CPU {cpu_model()}, {os.cpu_count()} cores; load average {os.getloadavg()[0]:.1f}; "
          f"numpy {np.__version__}; (times, runs) = ({args.times}, {args.runs}); "
          f"medians of {args.repeats}")
    total = {"numpy": 0.0, "order_stats": 0.0}
    for name, a in _series(args, np.random.default_rng(args.seed)).items():
        res: dict[str, list] = {"numpy": [], "order_stats": []}
        for _ in range(args.repeats):
            b = a.copy()  # numpy partitions its input (overwrite_input, as the summary)
            c, w = time.thread_time(), time.perf_counter()
            ref = _numpy(b)
            res["numpy"].append((time.thread_time() - c, time.perf_counter() - w))
            del b
            c, w = time.thread_time(), time.perf_counter()
            got, status = ost._bands(a)
            res["order_stats"].append((time.thread_time() - c, time.perf_counter() - w))
        cpu = {k: float(np.median([x for x, _ in v])) for k, v in res.items()}
        wall = {k: float(np.median([y for _, y in v])) for k, v in res.items()}
        for k in total:
            total[k] += cpu[k]
        again = int(np.count_nonzero(status & 4))
        numpys = int(np.count_nonzero((status & 3) == 2))
        print(f"  {name:24s} numpy cpu {cpu['numpy']:.3f} s (wall {wall['numpy']:.3f})  "
              f"order_stats cpu {cpu['order_stats']:.4f} s (wall {wall['order_stats']:.4f})  "
              f"x{cpu['numpy'] / cpu['order_stats']:.1f}  same bits: {_same_bits(got, ref)}  "
              f"rows done again {again}, numpy's {numpys}")
    print(f"  all series: numpy cpu {total['numpy']:.3f} s, order_stats cpu "
          f"{total['order_stats']:.3f} s, x{total['numpy'] / total['order_stats']:.1f}")
    if args.load:
        _load_times()


if __name__ == "__main__":
    main()
