"""Are the outputs of this checkout bit-identical to another commit's? Not a test.

    # in a checkout of the other commit, with its own environment:
    python benchmarks/outputs_vs_commit.py --save /tmp/outs
    # here:
    python benchmarks/outputs_vs_commit.py --compare /tmp/outs

Cases: the paper scenario (40 runs, seed 3, mode switches in most), the paper with each
controller law and the conventional observer, the paper with smooth signals (no breaks:
benchmarks/data/paper_nobreaks.toml), and a randomised 3-mode matrices scenario (40 runs, the
NFTSM with chi > 0, a random initial mode and x0) with and without a piecewise fault. For each,
x, xhat, g, ghat, u and the mode: bit-identical, or the largest difference and the first time
at which any run differs.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent
PAPER_NB = str(HERE / "data" / "paper_nobreaks.toml")
KEYS = ("x", "xhat", "g", "ghat", "u", "mode")


def _matrices(breaks: bool) -> dict:
    rng = np.random.default_rng(7)
    A = [[[0, 0, 1, 0], [0, 0, 0, 1], list(rng.normal(size=4)), list(rng.normal(size=4))]
         for _ in range(3)]
    B = [[[0, 0], [0, 0], [1 + rng.random(), 0.3 * rng.random()],
          [0.2 * rng.random(), 1 + rng.random()]] for _ in range(3)]
    d = [{"until": 0.3, "expr": "0"}, {"expr": "0.5*sin(3*t)"}] if breaks else "0.5*sin(3*t)"
    return {"name": "random", "plant": {
        "kind": "matrices", "A": A, "B": B, "C": np.eye(4).tolist(),
        "F": [[0, 0], [0, 0], [1, 0], [0, 1]]},
        "markov": {"generator": [[-3, 2, 1], [1, -2, 1], [2, 2, -4]], "initial_mode": 2},
        "initial": {"x": [0.3, -0.2, 0.1, 0.0]},
        "controller": {"law": "nftsm", "k2": 10.0, "chi": 0.3},
        "signals": {"d": d}, "channels": {"g": ["d", "0.2"], "f": ["0.1*cos(t)", "0"]},
        "randomize": {"initial_mode": "stationary", "x0_spread": [0.1, 0.1, 0.0, 0.0]},
        "simulation": {"horizon": 2.0, "control_rate": 200.0, "substeps": 2}}


def cases():
    import mjftc

    try:
        from mjftc.scenario.schema import scenario_from_dict
    except ImportError:  # before the scenario package
        from mjftc.config import scenario_from_dict
    yield "paper", mjftc.simulate("paper", runs=40, seed=3)
    for law in ("ntsm", "smc", "pd"):
        yield f"paper_{law}", mjftc.simulate("paper", runs=3, seed=3, controller=law)
    yield "paper_conventional", mjftc.simulate("paper", runs=3, seed=3, observer="conventional")
    yield "paper_nobreaks", mjftc.simulate(PAPER_NB, runs=40, seed=3)
    for b in (True, False):
        sc = scenario_from_dict(_matrices(b), "random")
        yield f"matrices_{'breaks' if b else 'nobreaks'}", mjftc.simulate(sc, runs=40, seed=11)


def main() -> int:
    ap = argparse.ArgumentParser()
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--save", type=Path)
    g.add_argument("--compare", type=Path)
    a = ap.parse_args()
    for name, res in cases():
        arrs = {k: np.asarray(getattr(res, k)) for k in KEYS}
        if a.save:
            a.save.mkdir(parents=True, exist_ok=True)
            np.savez(a.save / f"{name}.npz", t=res.t, **arrs)
            continue
        ref = np.load(a.compare / f"{name}.npz")
        # time is axis 1 of every record: the samples at which any run or component differs
        diff = [np.flatnonzero(np.any(arrs[k] != ref[k],
                                      axis=tuple(i for i in range(arrs[k].ndim) if i != 1)))
                for k in KEYS]
        rows = np.concatenate(diff)
        if rows.size == 0:
            print(f"{name}: bit-identical")
        else:
            worst = max(float(np.nanmax(np.abs(arrs[k] - ref[k]))) for k in KEYS)
            print(f"{name}: differs from t = {res.t[rows.min()]:.6g} s on (max |difference| "
                  f"{worst:.3g})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
