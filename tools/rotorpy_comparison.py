"""Our rotor plant vs RotorPy on the same scenario and mode path (issue 12 item 3):
FAFE and the conventional observer, NFTSM and PD, each on our numpy plant (the reference
loop) and on RotorPy's vehicle with the same parameters (``--vehicle ours``).

    python tools/rotorpy_comparison.py --out DIR [--run 8] [--horizon 10] [--kind known]
    python tools/rotorpy_comparison.py --out DIR --paths 6

Writes DIR/comparison.md (the table of docs/ROTORS_ROTORPY.md) and DIR/attitude.png
(|angle| over time, both plants, every variant). Seed 1; run 8's path has modes 1, 4, 1, 3,
1, 4, 3 (several rotor faults after 3 s). ``--paths N``: instead, FAFE + NFTSM and FAFE + PD
on runs 0..N-1 on both plants, DIR/paths.md (max |angle| after 3 s per run and law).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import time
from pathlib import Path

import numpy as np


def outcome(t, x, sat):
    late = t >= 3.0
    ang = np.sqrt(np.sum(x[late, :3] ** 2, axis=1))
    return float(np.abs(x[late, :3]).max()), float(np.sqrt(np.mean(ang ** 2))), \
        float(np.mean(sat))


def main():
    from matplotlib.figure import Figure

    import mjftc
    from mjftc.api import prepare
    from mjftc.integrations.rotorpy import rotorpy_problem, rotorpy_run
    from mjftc.io import atomic_write_text
    from mjftc.model.mode_information import ModeInformation
    from mjftc.sim.reference import reference_run

    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--run", type=int, default=8)
    ap.add_argument("--horizon", type=float, default=10.0)
    ap.add_argument("--kind", default="known", help="mode information: known | delayed")
    ap.add_argument("--paths", type=int, default=0)
    a = ap.parse_args()
    sc = mjftc.load_scenario("qdrone-rotors").model_copy(deep=True)
    sc.mode_information = ModeInformation(kind=a.kind, delay=0.05 if a.kind == "delayed"
                                          else 0.0)
    sc.simulation.horizon = a.horizon
    a.out.mkdir(parents=True, exist_ok=True)
    if a.paths:
        return paths_table(sc, a)
    rows, curves = [], []
    for obs in ("fafe", "conventional"):
        for ctrl in ("nftsm", "pd"):
            _, pb = prepare(sc, observer=obs, controller=ctrl)
            t0 = time.perf_counter()
            r = reference_run(pb, seed=1, run=a.run)
            t_ours = time.perf_counter() - t0
            _, pb2, veh = rotorpy_problem(sc, observer=obs, controller=ctrl)
            t0 = time.perf_counter()
            res = rotorpy_run(pb2, veh, seed=1, run=a.run)
            t_rp = time.perf_counter() - t0
            o = outcome(r.t, r.x, r.saturated)
            p = outcome(res.t, res.x[0], res.plant["saturated"][0])
            dev = float(np.abs(res.x[0][:, :3] - r.x[:, :3]).max())
            rows.append((obs, ctrl, *o, *p, dev, t_ours, t_rp))
            curves.append((f"{obs}+{ctrl}", r.t, r.x[:, :3], res.x[0][:, :3]))
            print(rows[-1], flush=True)
    path = r.path
    lines = [f"qdrone-rotors, mode information {a.kind}, seed 1, run {a.run} (mode path: "
             + ", ".join(f"{m + 1} from {s:.2f} s" for s, m in zip(path.times, path.modes,
                                                                 strict=True))
             + f"), {a.horizon:g} s at 1 kHz", "",
             "| observer | controller | ours: max abs angle after 3 s (rad) | ours: RMS angle "
             "after 3 s (rad) | ours: saturated | RotorPy: max abs angle after 3 s (rad) | "
             "RotorPy: RMS angle after 3 s (rad) | RotorPy: saturated | max abs angle "
             "difference (rad) | s ours | s RotorPy |", "|---" * 11 + "|"]
    for r_ in rows:
        lines.append(f"| {r_[0]} | {r_[1]} | {r_[2]:.4g} | {r_[3]:.4g} | {100 * r_[4]:.1f} % | "
                     f"{r_[5]:.4g} | {r_[6]:.4g} | {100 * r_[7]:.1f} % | {r_[8]:.3g} | "
                     f"{r_[9]:.1f} | {r_[10]:.1f} |")
    atomic_write_text(a.out / "comparison.md", "\n".join(lines) + "\n")
    fig = Figure(figsize=(9, 6.5), layout="constrained")
    axs = fig.subplots(len(curves), 1, sharex=True)
    for ax, (name, t, xo, xr) in zip(axs, curves, strict=True):
        ax.plot(t, np.abs(xo).max(axis=1), lw=0.8, label="ours (numpy plant)")
        ax.plot(t, np.abs(xr).max(axis=1), lw=0.8, ls="--", label="RotorPy")
        ax.set_yscale("log")
        ax.set_ylabel("max |angle| (rad)")
        ax.set_title(name, fontsize=9)
        for s in path.times[1:]:
            ax.axvline(s, color="0.8", lw=0.5)
    axs[0].legend(fontsize=8)
    axs[-1].set_xlabel("t (s)")
    fig.suptitle("Our rotor plant vs RotorPy, one mode path of the scenario, same flight "
                 "computer (grey lines: mode switches)", fontsize=10)
    tmp = a.out / ".attitude.png.tmp"
    fig.savefig(tmp, dpi=110, format="png")
    os.replace(tmp, a.out / "attitude.png")
    print((a.out / "comparison.md").read_text())


def paths_table(sc, a):
    """max |angle| after 3 s of FAFE + NFTSM and FAFE + PD on runs 0..N-1, both plants."""
    from mjftc.api import prepare
    from mjftc.integrations.rotorpy import rotorpy_problem, rotorpy_run
    from mjftc.io import atomic_write_text
    from mjftc.sim.reference import reference_run

    lines = [f"qdrone-rotors, mode information {a.kind}, seed 1, {a.horizon:g} s at 1 kHz: "
             "max abs angle after 3 s (rad)", "",
             "| run | faulty after 3 s | ours NFTSM | ours PD | RotorPy NFTSM | RotorPy PD |",
             "|---" * 6 + "|"]
    v = []
    for run in range(a.paths):
        row = []
        for plant in ("ours", "rotorpy"):
            for ctrl in ("nftsm", "pd"):
                if plant == "ours":
                    r = reference_run(prepare(sc, controller=ctrl)[1], seed=1, run=run)
                    t, x, md = r.t, r.x, r.mode
                else:
                    _, pb, veh = rotorpy_problem(sc, controller=ctrl)
                    res = rotorpy_run(pb, veh, seed=1, run=run)
                    t, x, md = res.t, res.x[0], res.mode[0]
                row.append(float(np.abs(x[t >= 3.0, :3]).max()))
        frac = float((md[t >= 3.0] > 0).mean())
        v.append(row)
        lines.append(f"| {run} | {100 * frac:.0f} % | " + " | ".join(f"{q:.4f}" for q in row)
                     + " |")
        print(lines[-1], flush=True)
    v = np.array(v)
    lines.append("| mean | | " + " | ".join(f"{q:.4f}" for q in v.mean(axis=0)) + " |")
    lines += ["", f"PD below NFTSM: ours {int((v[:, 1] < v[:, 0]).sum())} of {len(v)}, "
              f"RotorPy {int((v[:, 3] < v[:, 2]).sum())} of {len(v)}"]
    atomic_write_text(a.out / "paths.md", "\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
