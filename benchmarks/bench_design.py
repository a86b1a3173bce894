"""Time ``design_lmi`` on the paper scenario with Clarabel and SCS (not a test).

Median of several calls after one warm-up (cvxpy import and first compilation excluded):
the whole call (build + solve + certificate) and the solver's own time.
Target: whole call under 0.5 s with Clarabel. Run: ``python benchmarks/bench_design.py``.
"""

from __future__ import annotations

import os

# as the command line runs the library (mjftc/cli/__init__.py): one BLAS thread, set before
# numpy is imported (the library itself leaves the environment alone)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import statistics
import time

from mjftc.design.lmi import design_lmi
from mjftc.scenario.assemble import build_system
from mjftc.scenario.schema import resolve_scenario


def bench(system, solver: str, reps: int = 5):
    design_lmi(system, zeta=1.0, solver=solver, Ts=1e-3)  # warm-up
    whole, solve = [], []
    for _ in range(reps):
        t0 = time.perf_counter()
        g = design_lmi(system, zeta=1.0, solver=solver, Ts=1e-3)
        whole.append(time.perf_counter() - t0)
        solve.append(g.design["solve_time_s"])
    return statistics.median(whole), statistics.median(solve), g.design["ms_abscissa"]


def main():
    system = build_system(resolve_scenario("paper"))
    print(f"{'solver':10s} {'whole call (s)':>15s} {'solve (s)':>10s} {'ms abscissa (1/s)':>18s}")
    for solver in ("clarabel", "scs"):
        w, s, a = bench(system, solver)
        print(f"{solver:10s} {w:15.3f} {s:10.3f} {a:18.4g}")


if __name__ == "__main__":
    main()
