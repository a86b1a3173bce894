"""Our rotor plant vs RotorPy on the same scenario and mode path (issue 12 item 3):
FAFE and the conventional observer, NFTSM and PD, each on our numpy plant (the reference
loop) and on RotorPy's vehicle with the same parameters (``--vehicle ours``).

    python tools/rotorpy_comparison.py --out DIR [--run 8] [--horizon 10] [--kind known]
    python tools/rotorpy_comparison.py --out DIR --paths 6

Writes DIR/comparison.md (the table of docs/ROTORS_ROTORPY.md), comparison.json and
DIR/attitude.png (|angle| over time, both plants, every variant), through
:func:`mjftc.integrations.rotorpy_compare.plant_comparison` (which ``mjftc reproduce`` runs
when RotorPy is installed). Seed 1; run 8's path has modes 1, 4, 1, 3,
1, 4, 3 (several rotor faults after 3 s). ``--paths N``: instead, FAFE + NFTSM and FAFE + PD
on runs 0..N-1 on both plants, DIR/paths.md (max |angle| after 3 s per run and law).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
from pathlib import Path

import numpy as np


def main():
    from mjftc.integrations.rotorpy_compare import plant_comparison

    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--run", type=int, default=8)
    ap.add_argument("--horizon", type=float, default=10.0)
    ap.add_argument("--kind", default="known", help="mode information: known | delayed")
    ap.add_argument("--paths", type=int, default=0)
    a = ap.parse_args()
    if a.paths:
        import mjftc
        from mjftc.model.mode_information import ModeInformation

        sc = mjftc.load_scenario("qdrone-rotors").model_copy(deep=True)
        sc.mode_information = ModeInformation(kind=a.kind, delay=0.05 if a.kind == "delayed"
                                              else 0.0)
        sc.simulation.horizon = a.horizon
        a.out.mkdir(parents=True, exist_ok=True)
        return paths_table(sc, a)
    for line in plant_comparison(a.out, run=a.run, horizon=a.horizon, kind=a.kind):
        print(line, flush=True)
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
