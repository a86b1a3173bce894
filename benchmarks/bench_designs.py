"""Time one design of each kind for the paper's plant (4 modes; 4 detected modes), the whole
call (build + solve + the exact certificate). Issue 13's target: each <= 2 s.

Run: ``python benchmarks/bench_designs.py [--repeats 3]``. Median after one warm-up (cvxpy's
import and first compilation excluded), alpha = 0 (no decay bisection), Clarabel.
"""

from __future__ import annotations

import os

# as the command line runs the library (mjftc/cli/__init__.py): one BLAS thread
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import statistics
import time

from mjftc.design.asynchronous import design_asynchronous
from mjftc.design.lmi import design_lmi
from mjftc.model.detector import DetectorModel
from mjftc.scenario.assemble import build_system, build_system_partial
from mjftc.scenario.schema import resolve_scenario, scenario_from_dict

PARTIAL = [[-0.36, "?", "?", 0.04], ["?", "?", 0.16, 0.04],
           [0.64, 0.16, -0.84, 0.04], [0.64, "?", 0.16, "?"]]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    sc = resolve_scenario("paper")
    system = build_system(sc)
    d = sc.model_dump(mode="json", exclude={"base_dir"})
    d["markov"]["generator"] = PARTIAL
    psys, rates = build_system_partial(scenario_from_dict(d, "partial"))
    kw = dict(zeta=1.0, Lambda_scale=1000.0, Ts=1e-3)
    kinds = {
        "lmi (Theorem 1)": lambda: design_lmi(system, **kw),
        "lmi-mode-independent": lambda: design_lmi(system, mode_independent=True, **kw),
        "lmi, '?' rates (4 unknown)": lambda: design_lmi(psys, rates=rates, **kw),
        "lmi-asynchronous (16 pairs)": lambda: design_asynchronous(
            system, DetectorModel(0.02, 0.1), **kw),
    }
    print(f"{'design':30s} {'whole call (s)':>15s} {'solve (s)':>10s} {'ms abscissa':>12s}")
    for name, f in kinds.items():
        f()
        whole, solve = [], []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            g = f()
            whole.append(time.perf_counter() - t0)
            solve.append(g.design["solve_time_s"])
        print(f"{name:30s} {statistics.median(whole):15.3f} {statistics.median(solve):10.3f} "
              f"{g.design['ms_abscissa']:12.4g}")


if __name__ == "__main__":
    main()
