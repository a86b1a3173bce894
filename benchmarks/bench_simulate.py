"""One 10 s paper run: mjftc's sampled-data kernel vs python-control's input_output_response.

python-control simulates the same closed loop in continuous time (plant, observer (26) with
(28) in integrated form, the NFTSM law (its numpy step) inside one right-hand side, mode from
the same sampled path), RK45 on the 1 kHz output grid. Also times `mjftc simulate paper`
as a whole process (start to files written), warm compile cache. Medians of several repeats.

    python benchmarks/bench_simulate.py [--repeats 5]
"""

from __future__ import annotations

import os

# as the command line runs the library (mjftc/cli/__init__.py): one BLAS thread, set before
# numpy is imported (the library itself leaves the environment alone)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np


def mjftc_run(pb):
    from mjftc.sim.engine import simulate_problem

    return simulate_problem(pb, seed=1)


def python_control_system(pb, path):
    import control

    sysm, g, c, sig = pb.system, pb.gains, pb.controller, pb.signals
    n, r = sysm.n, sysm.r
    K = np.einsum("ab,ibp->iap", g.Lambda, g.T)
    zeta = g.zeta

    def law(xh, gh, f, i):  # the law's numpy reference (mjftc.control)
        return c.step(xh, gh, i, f)

    def upd(t, z, u, params):
        i = int(path.mode_at(min(t, path.horizon - 1e-12)))
        x, xh, eta = z[:n], z[n:2 * n], z[2 * n:]
        f = sig.evaluate("f", [t])[0]
        gt = sig.evaluate("g", [t])[0]
        ey = sysm.C[i] @ (x - xh)
        gh = eta + zeta * K[i] @ ey
        uu = law(xh, gh, f, i)
        dx = sysm.A[i] @ x + sysm.B[i] @ (uu + f) + sysm.F[i] @ gt
        dxh = sysm.A[i] @ xh + sysm.B[i] @ (uu + f) + sysm.F[i] @ gh + g.L[i] @ ey
        return np.concatenate([dx, dxh, K[i] @ ey])

    return control.nlsys(upd, None, inputs=0, outputs=2 * n + r, states=2 * n + r,
                         name="closed_loop")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--pc-repeats", type=int, default=3)
    a = ap.parse_args()
    import control

    from mjftc.scenario.assemble import build_problem
    from mjftc.scenario.schema import resolve_scenario

    pb = build_problem(resolve_scenario("paper"))
    t0 = time.perf_counter()
    mjftc_run(pb)
    first = time.perf_counter() - t0
    tm = []
    for _ in range(a.repeats):
        t0 = time.perf_counter()
        res = mjftc_run(pb)
        tm.append(time.perf_counter() - t0)
    path = res.paths[0]
    cl = python_control_system(pb, path)
    z0 = np.concatenate([pb.x0, pb.xhat0, pb.ghat0])
    T = np.arange(pb.nsteps + 1) * pb.Ts
    tp = []
    for _ in range(a.pc_repeats):
        t0 = time.perf_counter()
        resp = control.input_output_response(cl, T, 0, z0)
        tp.append(time.perf_counter() - t0)
    x_pc = resp.states[:6].T
    late = T > 3
    proc = []
    with tempfile.TemporaryDirectory() as d:
        for k in range(a.repeats):
            t0 = time.perf_counter()
            subprocess.run(["mjftc", "simulate", "paper", "--out", f"{d}/o{k}"], check=True,
                           capture_output=True)
            proc.append(time.perf_counter() - t0)
    mm, mp = statistics.median(tm), statistics.median(tp)
    print("| what | median [s] |")
    print("|---|---|")
    print(f"| mjftc simulate_problem, one 10 s run, 1 kHz, RK4 (first call: {first:.2f} s; "
          f"range {min(tm):.4f}-{max(tm):.4f}) | {mm:.4f} |")
    print(f"| python-control input_output_response, same closed loop (RK45; range "
          f"{min(tp):.2f}-{max(tp):.2f}) | {mp:.3f} |")
    print(f"| ratio python-control / mjftc | {mp / mm:.0f}x |")
    print(f"| `mjftc simulate paper`, process start to files written (warm; range "
          f"{min(proc):.2f}-{max(proc):.2f}) | {statistics.median(proc):.2f} |")
    print(f"\nmax |angle| for t > 3 s: mjftc {np.abs(res.x[0][late, :3]).max():.4f} rad, "
          f"python-control continuous-time loop {np.abs(x_pc[late, :3]).max():.4f} rad")
    return 0


if __name__ == "__main__":
    sys.exit(main())
