"""Our rotor plant against RotorPy on the same scenario and mode path (issue 12, item 3).

FAFE and the conventional observer, each with NFTSM and PD: the same flight computer flies
our nonlinear vehicle (the numpy reference loop of ``quadrotor-rotors``) and RotorPy's
``Multirotor`` with the same parameters (``vehicle = "ours"``), on one mode path of the
scenario's chain (seed 1, run 8 by default: modes 1, 4, 1, 3, 1, 4, 3, several rotor faults
after 3 s). Writes ``comparison.md`` (the table of docs/ROTORS_ROTORPY.md),
``comparison.json`` (the same rows as data) and ``attitude.png``/``.svg`` (max |angle| over
time, both plants, every variant). Used by ``mjftc reproduce`` when the ``[rotorpy]`` extra
is installed (about 55 CPU-s: four 10 s runs on RotorPy), and by
``tools/rotorpy_comparison.py``.
"""

from __future__ import annotations

import importlib.util
import io
import json
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

__all__ = ["available", "plant_comparison", "VARIANTS"]

#: (observer, controller) pairs compared
VARIANTS = (("fafe", "nftsm"), ("fafe", "pd"), ("conventional", "nftsm"),
            ("conventional", "pd"))
_COLS = ("observer", "controller", "ours_max_angle_after_3s", "ours_rms_angle_after_3s",
         "ours_saturated", "rotorpy_max_angle_after_3s", "rotorpy_rms_angle_after_3s",
         "rotorpy_saturated", "max_angle_difference", "seconds_ours", "seconds_rotorpy")


def available() -> bool:
    """Whether RotorPy (the ``[rotorpy]`` extra) is importable."""
    return importlib.util.find_spec("rotorpy") is not None


def _outcome(t, x, sat, after: float):
    late = t >= after
    ang = np.sqrt(np.sum(x[late, :3] ** 2, axis=1))
    return (float(np.abs(x[late, :3]).max()), float(np.sqrt(np.mean(ang ** 2))),
            float(np.mean(sat)))


def plant_comparison(out: Path, scenario="qdrone-rotors", *, run: int = 8, seed: int = 1,
                     horizon: float = 10.0, kind: str = "known",
                     variants=VARIANTS) -> Iterator[str]:
    """Run every variant on both plants, write the files into ``out``; yields progress."""
    from matplotlib.figure import Figure

    from ..api import prepare
    from ..io import atomic_write_bytes, atomic_write_text
    from ..model.mode_information import ModeInformation
    from ..scenario.schema import resolve_scenario
    from ..sim.reference import reference_run
    from .rotorpy import rotorpy_problem, rotorpy_run

    sc = resolve_scenario(scenario).model_copy(deep=True)
    sc.mode_information = ModeInformation(kind=kind, delay=0.05 if kind == "delayed" else 0.0)
    sc.simulation.horizon = horizon
    after = min(3.0, 0.5 * horizon)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows, curves, path = [], [], None
    for obs, ctrl in variants:
        _, pb = prepare(sc, observer=obs, controller=ctrl)
        t0 = time.perf_counter()
        r = reference_run(pb, seed=seed, run=run)
        t_ours = time.perf_counter() - t0
        _, pb2, veh = rotorpy_problem(sc, observer=obs, controller=ctrl)
        t0 = time.perf_counter()
        res = rotorpy_run(pb2, veh, seed=seed, run=run)
        t_rp = time.perf_counter() - t0
        o = _outcome(r.t, r.x, r.saturated, after)
        p = _outcome(res.t, res.x[0], res.plant["saturated"][0], after)
        dev = float(np.abs(res.x[0][:, :3] - r.x[:, :3]).max())
        rows.append(dict(zip(_COLS, (obs, ctrl, *o, *p, dev, t_ours, t_rp), strict=True)))
        curves.append((f"{obs} + {ctrl}", r.t, r.x[:, :3], res.x[0][:, :3]))
        path = r.path
        yield (f"rotorpy: {obs} + {ctrl}: max |angle| after {after:g} s ours {o[0]:.4g} rad, "
               f"RotorPy {p[0]:.4g} rad ({t_rp:.1f} s on RotorPy)")
    head = (f"{scenario}, mode information {kind}, seed {seed}, run {run} (mode path: "
            + ", ".join(f"{m + 1} from {s:.2f} s" for s, m in zip(path.times, path.modes,
                                                                strict=True))
            + f"), {horizon:g} s at {1.0 / pb.Ts:g} Hz; 'after': from {after:g} s on")
    lines = [head, "",
             "| observer | controller | ours: max abs angle after (rad) | ours: RMS angle "
             "after (rad) | ours: saturated | RotorPy: max abs angle after (rad) | "
             "RotorPy: RMS angle after (rad) | RotorPy: saturated | max abs angle "
             "difference (rad) | s ours | s RotorPy |", "|---" * 11 + "|"]
    for d in rows:
        v = list(d.values())
        lines.append(f"| {v[0]} | {v[1]} | {v[2]:.4g} | {v[3]:.4g} | {100 * v[4]:.1f} % | "
                     f"{v[5]:.4g} | {v[6]:.4g} | {100 * v[7]:.1f} % | {v[8]:.3g} | "
                     f"{v[9]:.1f} | {v[10]:.1f} |")
    fig = Figure(figsize=(9, 6.5), layout="constrained")
    axs = np.atleast_1d(fig.subplots(len(curves), 1, sharex=True))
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
    for fmt_ in ("png", "svg"):  # the SVG for the report page
        buf = io.BytesIO()
        fig.savefig(buf, dpi=110, format=fmt_)
        atomic_write_bytes(out / f"attitude.{fmt_}", buf.getvalue())
    atomic_write_text(out / "comparison.json", json.dumps(
        {"scenario": scenario, "seed": seed, "run": run, "horizon": horizon, "kind": kind,
         "after": after, "rows": rows}, indent=2) + "\n")
    atomic_write_text(out / "comparison.md", "\n".join(lines) + "\n")
    yield f"rotorpy: our plant vs RotorPy in {out}"
