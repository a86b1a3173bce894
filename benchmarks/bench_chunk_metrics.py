"""A campaign chunk's metrics: numpy's batch_metrics against the compiled pass
(mjftc.analysis.metrics_kernel), side by side in one process on the same kernel record.

    python benchmarks/bench_chunk_metrics.py [--runs 256] [--repeats 7]

The paper scenario (10 s at 1 kHz, recorded every 10 ms as a campaign records it), one
chunk of runs simulated once on the kernel; then both measure it, alternated, ``--repeats``
times: wall medians and ranges, the ratio, whether every leaf is the same bits, and the CPU
model. Not a test.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from _host import cpu  # noqa: E402 - benchmarks/, run as a script


def _same(a, b) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and np.array_equal(a, b, equal_nan=True)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=256)
    ap.add_argument("--repeats", type=int, default=7)
    a = ap.parse_args()
    from mjftc.analysis.metrics import batch_metrics
    from mjftc.analysis.metrics_kernel import kernel_batch_metrics
    from mjftc.api import prepare
    from mjftc.sim.engine import simulate_problem

    _, pb = prepare("paper")
    res = simulate_problem(pb, seed=1, runs=np.arange(a.runs), record_every=10,
                           engine="kernel")
    kernel_batch_metrics(res)  # compiled or loaded before timing
    same = _same(batch_metrics(res), kernel_batch_metrics(res))
    tn, tk = [], []
    for _ in range(a.repeats):
        t0 = time.perf_counter()
        batch_metrics(res, keep={})
        t1 = time.perf_counter()
        kernel_batch_metrics(res, keep={})
        t2 = time.perf_counter()
        tn.append(t1 - t0)
        tk.append(t2 - t1)
    mn, mk = float(np.median(tn)), float(np.median(tk))
    print(f"CPU: {cpu()}; {a.runs} paper runs, {res.t.size} record samples")
    print(f"numpy batch_metrics      {mn * 1e3:7.2f} ms (range {min(tn) * 1e3:.2f}-"
          f"{max(tn) * 1e3:.2f})")
    print(f"compiled metrics pass    {mk * 1e3:7.2f} ms (range {min(tk) * 1e3:.2f}-"
          f"{max(tk) * 1e3:.2f})")
    print(f"ratio {mn / mk:.2f}x; every leaf the same bits: {same}")


if __name__ == "__main__":
    main()
