"""Monte Carlo throughput and memory: mjftc campaigns vs python-control per path.

    python benchmarks/bench_montecarlo.py [--sizes 1,10,100,1000,10000] [--big] [--workers 1]
        [--repeats 3] [--phases]

For each N: a full ``mjftc montecarlo`` campaign of the paper scenario (10 s at 1 kHz) in a
fresh subprocess (wall time incl. process start-up, the numba cache load and the summary; its
CPU seconds, user + system of the child),
runs/s, trajectory-steps/s (N * 10^4 / wall), the peak of the command's RSS and all its
descendants' summed (sampled every 50 ms: the painter, the store's process and the
painter's children; shared pages counted once per process) and the subprocess's peak RSS
(ru_maxrss of the children). ``--big`` adds N = 10^5 (memory). Also the kernel alone
(simulate_problem, in-process, warm) for N = 1024.

Peer: python-control ``input_output_response`` on one path of the same closed loop,
simplified to continuous time: plant x' = A_i x + B_i (u + f) + F_i g, observer (26) with
the FAFE law written as ghat' = K (e_y + zeta e_y') and the PD-like law
u = B2^+ (-kp z1 - kd z1' - A21 x1 - A22 x2 - F2 ghat) - f on xhat (documented
simplification of the NFTSM law), mode switching by the sampled path, RK45 (solve_ivp's
default), evaluated on the 1 kHz grid. Not a test.
"""

from __future__ import annotations

import os

# as the command line runs the library (mjftc/cli/__init__.py): one BLAS thread, set before
# numpy is imported (the library itself leaves the environment alone)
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

import numpy as np

BIN = Path(sys.executable).parent / "mjftc"


def campaign(N: int, workers: int, repeats: int = 1) -> dict:
    runs = [_campaign(N, workers) for _ in range(repeats)]
    walls = sorted(r["wall_s"] for r in runs)
    med = walls[len(walls) // 2]
    cpus = sorted(r["cpu_s"] for r in runs)
    return {"N": N, "wall_s": med, "wall_range_s": [walls[0], walls[-1]],
            "cpu_s": cpus[len(cpus) // 2], "cpu_range_s": [cpus[0], cpus[-1]],
            "runs_per_s": N / med,
            "steps_per_s": N * 10_000 / med,
            "peak_rss_MiB": max(r["peak_rss_MiB"] for r in runs),
            "peak_rss_with_children_MiB": max(r["peak_rss_with_children_MiB"] for r in runs)}


def phases(N: int = 10_000) -> dict:
    """Where a campaign's wall time goes: the campaign of ``mjftc montecarlo``
    (run_campaign_with_figures) in this process (the in-process
    executor: one chunk thread per core), with wall-clock timers around its parts. The
    chunks run in two threads, concurrently with the writes of the main thread, so the parts
    add up to more than the wall time (the chunk parts are summed over both threads)."""
    import collections

    import mjftc.campaign.runner as M
    import mjftc.campaign.storage as st
    import mjftc.report.campaign_figures as F
    import mjftc.sim.engine as E

    acc: dict = collections.defaultdict(float)

    def timed(mod, name, key):
        f = getattr(mod, name)

        def w(*a, **k):
            t0 = time.perf_counter()
            try:
                return f(*a, **k)
            finally:
                acc[key] += time.perf_counter() - t0
        setattr(mod, name, w)
        return mod, name, f

    def kernel_timed(st, _kf=E.kernel_for):
        k = _kf(st)

        def w(*a):
            t0 = time.perf_counter()
            try:
                return k(*a)
            finally:
                acc["  of which the compiled kernel"] += time.perf_counter() - t0
        return w

    saved = [timed(M, "compute_chunk", "chunks, summed over the chunk threads (all)"),
             (E, "kernel_for", E.kernel_for),
             timed(M, "chunk_arrays", "  of which the chunk's metrics and norms"),
             timed(st, "write_chunk", "store writes (main thread)"),
             *([timed(M.Record, "add", "summary's reduction of the chunks (main thread)")]
               if hasattr(M, "Record") else []),
             timed(M, "summarize", "summary.json (and figures drawn beside its bands)"),
             # what run_campaign_with_figures calls (write_figures before camp16)
             timed(F, "_write_figures" if hasattr(F, "_write_figures") else "write_figures",
                   "figures (after summary.json)")]
    E.kernel_for = kernel_timed
    out = Path(tempfile.mkdtemp(prefix="bench_ph_")) / "mc"
    t0 = time.perf_counter()
    F.run_campaign_with_figures("paper", out, runs=N, workers=1)
    wall = time.perf_counter() - t0
    for mod, name, f in saved:
        setattr(mod, name, f)
    shutil.rmtree(out.parent, ignore_errors=True)
    return {"N": N, "run_campaign_wall_s": wall, **dict(acc)}


def _campaign(N: int, workers: int) -> dict:
    out = Path(tempfile.mkdtemp(prefix="bench_mc_")) / "mc"
    cmd = [str(BIN), "montecarlo", "paper", "--runs", str(N), "--out", str(out),
           "--workers", str(workers)]  # the default chunk (256 runs), as a user runs it
    ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    before = ru0.ru_maxrss
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    # the command and its painter process (mjftc.report.painter) together, sampled every
    # 50 ms: what the machine must hold (ru_maxrss is the largest single process)
    peak_sum = 0
    while p.poll() is None:
        peak_sum = max(peak_sum, _rss_kib(p.pid) + sum(_rss_kib(c) for c in _descendants(p.pid)))
        time.sleep(0.05)
    _, err = p.communicate()
    wall = time.perf_counter() - t0
    ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    after = ru1.ru_maxrss
    cpu = ru1.ru_utime - ru0.ru_utime + ru1.ru_stime - ru0.ru_stime
    if p.returncode:
        raise SystemExit(err)
    shutil.rmtree(out.parent, ignore_errors=True)
    steps = N * 10_000
    return {"N": N, "wall_s": wall, "cpu_s": cpu, "runs_per_s": N / wall,
            "steps_per_s": steps / wall, "peak_rss_MiB": max(after, before) / 1024,
            "peak_rss_with_children_MiB": peak_sum / 1024}


def _rss_kib(pid: int) -> int:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        pass
    return 0


def _children(pid: int) -> list[int]:
    try:
        return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


def _descendants(pid: int) -> list[int]:
    """Every process below ``pid`` (the painter, the store's process, the painter's
    children); their RSS summed counts the pages they share once per process: an upper
    bound of what the machine must hold."""
    out, todo = [], _children(pid)
    while todo:
        c = todo.pop()
        out.append(c)
        todo += _children(c)
    return out


def kernel_only(N: int = 1024, repeats: int = 3) -> dict:
    from mjftc.api import prepare
    from mjftc.sim.engine import simulate_problem

    _, pb = prepare("paper")
    simulate_problem(pb, seed=1, runs=8, record_every=10)  # warm
    walls = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        simulate_problem(pb, seed=1, runs=N, record_every=10)
        walls.append(time.perf_counter() - t0)
    wall = sorted(walls)[len(walls) // 2]
    return {"N": N, "wall_s": wall, "wall_range_s": [min(walls), max(walls)],
            "steps_per_s": N * pb.nsteps / wall}


def python_control_per_path() -> dict:
    import control as ct

    from mjftc.api import prepare
    from mjftc.scenario.assemble import build_problem  # noqa: F401

    sc, pb = prepare("paper")
    s, g, so = pb.system, pb.gains, pb.second_order
    _, _, _, path = pb.draw_run(1, 0)
    Kg = np.einsum("ab,ibp->iap", g.Lambda, g.T)
    n, r, k = s.n, s.r, so.k
    kp, kd = 25.0, 10.0
    sig = pb.signals

    def rhs(t, z, u_, params):
        i = int(path.mode_at(min(t, path.horizon)))
        x, xh, gh = z[:n], z[n:2 * n], z[2 * n:]
        gt = sig.evaluate("g", [t])[0]
        ft = sig.evaluate("f", [t])[0]
        ad = -kp * xh[:k] - kd * xh[k:] - so.A21[i] @ xh[:k] - so.A22[i] @ xh[k:] - so.F2[i] @ gh
        u = so.B2pinv[i] @ ad - ft
        ey = s.C[i] @ (x - xh)
        dx = s.A[i] @ x + s.B[i] @ (u + ft) + s.F[i] @ gt
        dxh = s.A[i] @ xh + s.B[i] @ (u + ft) + s.F[i] @ gh + g.L[i] @ ey
        dey = s.C[i] @ (dx - dxh)
        dgh = Kg[i] @ (ey + g.zeta * dey)
        return np.concatenate([dx, dxh, dgh])

    sysnl = ct.nlsys(rhs, None, inputs=0, states=2 * n + r, outputs=2 * n + r)
    T = np.arange(pb.nsteps + 1) * pb.Ts
    z0 = np.concatenate([pb.x0, pb.xhat0, pb.ghat0])
    t0 = time.perf_counter()
    ct.input_output_response(sysnl, T, 0, z0)
    wall = time.perf_counter() - t0
    return {"wall_s": wall, "steps_per_s": pb.nsteps / wall}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="1,10,100,1000,10000")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--big", action="store_true", help="also N = 100000 (memory)")
    ap.add_argument("--repeats", type=int, default=1, help="campaigns per N (median)")
    ap.add_argument("--phases", action="store_true",
                    help="also time the parts of a 10^4-run campaign in this process")
    a = ap.parse_args()
    sizes = [int(x) for x in a.sizes.split(",")] + ([100_000] if a.big else [])
    rows = [campaign(N, a.workers, a.repeats if N <= 10_000 else 1) for N in sizes]
    kos = [kernel_only(1024), kernel_only(10_000, 1)]
    pc = python_control_per_path()
    ph = phases() if a.phases else None
    print("\n| N | wall [s] (median, range) | CPU [s] (median, range) | runs/s "
          "| trajectory-steps/s | peak RSS [MiB] | with its painter [MiB] |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        lo, hi = r["wall_range_s"]
        clo, chi = r["cpu_range_s"]
        print(f"| {r['N']} | {r['wall_s']:.2f} ({lo:.2f}-{hi:.2f}) | {r['cpu_s']:.2f} "
              f"({clo:.2f}-{chi:.2f}) | {r['runs_per_s']:.1f} | {r['steps_per_s']:.3g} "
              f"| {r['peak_rss_MiB']:.0f} | {r['peak_rss_with_children_MiB']:.0f} |")
    for ko in kos:
        print(f"\nkernel only (simulate_problem, N = {ko['N']}, warm): {ko['wall_s']:.2f} s, "
              f"{ko['steps_per_s']:.3g} steps/s")
    ko = kos[0]
    if ph:
        print(f"\nparts of a {ph['N']}-run campaign in one process "
              f"(run_campaign {ph['run_campaign_wall_s']:.2f} s wall):")
        for k, v in ph.items():
            if k not in ("N", "run_campaign_wall_s"):
                print(f"  {k:45s} {v:6.2f} s")
    print(f"python-control input_output_response, one 10 s path: {pc['wall_s']:.2f} s "
          f"({pc['steps_per_s']:.3g} steps/s on the 1 kHz grid); ratio kernel/python-control "
          f"= {ko['steps_per_s'] / pc['steps_per_s']:.0f}x")
    print(json.dumps({"campaign": rows, "kernel": kos, "python_control": pc, "phases": ph}))


if __name__ == "__main__":
    main()
