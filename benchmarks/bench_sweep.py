"""A sweep against the same runs as one campaign (issue 15's speed target: at most 1.5x).

    python benchmarks/bench_sweep.py [--points 20] [--runs 1000] [--repeats 3]
        [--key observer.zeta] [--range 0.5:1.5]

Whole commands in fresh processes, alternating so both see the same machine load:
``mjftc sweep paper --set KEY=A:B:P --runs N`` (P points of N runs: store, per-point
summaries, the sweep's figure) and ``mjftc montecarlo paper --runs P*N`` (one campaign of
the same number of runs: store, summary, its four figures); wall time from process start
to exit, the median of the repeats and their range, and the ratio of the medians. Both on
the kernel the campaign machinery picks (the specialised one when it is compiled: the
sweep's 20 zeta points share one structure). Prints the CPU, the core count and the load
average before and after. Not a test.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _host import cpu  # noqa: E402 - benchmarks/, run as a script

BIN = Path(sys.executable).parent / "mjftc"




def _timed(args: list[str]) -> float:
    t0 = time.perf_counter()
    r = subprocess.run([str(BIN), *args], capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(args)} failed ({r.returncode}): {r.stderr.strip()}")
    return wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=20)
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--key", default="observer.zeta")
    ap.add_argument("--range", default="0.5:1.5", help="A:B of the swept values")
    a = ap.parse_args()
    total = a.points * a.runs
    sets = f"{a.key}={a.range}:{a.points}"
    env_note = {k: os.environ.get(k) for k in ("MJFTC_KERNEL_SPECIALIZE", "MJFTC_ENGINE")}
    print(f"cpu: {cpu()}, {os.cpu_count()} cores; load average {os.getloadavg()}; "
          f"env {env_note}", flush=True)
    sweeps, camps = [], []
    with tempfile.TemporaryDirectory(prefix="mjftc-bench-sweep-") as tmp:
        tmp = Path(tmp)
        # warm the kernel cache and the design cache once (not timed)
        _timed(["sweep", "paper", "--set", sets, "--runs", "16", "--out", str(tmp / "w")])
        for i in range(a.repeats):
            for which in ("sweep", "campaign") if i % 2 == 0 else ("campaign", "sweep"):
                out = tmp / f"{which}{i}"
                if which == "sweep":
                    w = _timed(["sweep", "paper", "--set", sets, "--runs", str(a.runs),
                                "--out", str(out)])
                    sweeps.append(w)
                else:
                    w = _timed(["montecarlo", "paper", "--runs", str(total), "--out",
                                str(out)])
                    camps.append(w)
                print(f"  {which:8s} repeat {i + 1}: {w:.2f} s", flush=True)
                shutil.rmtree(out)
    med = lambda v: sorted(v)[len(v) // 2]  # noqa: E731
    res = {"cpu": cpu(), "cores": os.cpu_count(), "points": a.points, "runs": a.runs,
           "set": sets, "sweep_wall_s": med(sweeps), "sweep_range_s": [min(sweeps), max(sweeps)],
           "campaign_runs": total, "campaign_wall_s": med(camps),
           "campaign_range_s": [min(camps), max(camps)],
           "ratio": med(sweeps) / med(camps), "target_ratio": 1.5,
           "load_average_after": os.getloadavg()}
    print(json.dumps(res, indent=1))
    print(f"sweep {a.points} x {a.runs} runs: {res['sweep_wall_s']:.2f} s "
          f"({min(sweeps):.2f}-{max(sweeps):.2f}); one campaign of {total} runs: "
          f"{res['campaign_wall_s']:.2f} s ({min(camps):.2f}-{max(camps):.2f}); ratio "
          f"{res['ratio']:.2f} (target <= 1.5)")


if __name__ == "__main__":
    main()
