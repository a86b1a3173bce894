"""The robustness study's files: robustness.csv, robustness.md and robustness.png (mean and
95th percentile of max |angle| after 3 s per row and observer), written into a staged
directory so a failed command leaves nothing half-written."""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np

from ..analysis.robustness import COLUMNS, OBSERVER_LAWS, ROWS
from ..io import atomic_write_bytes, atomic_write_text, staged_dir

__all__ = ["write_robustness"]

_HEAD = {"diverged": "diverged", "max_angle_after_3s_mean": "max |angle| after 3 s, mean (rad)",
         "max_angle_after_3s_p95": "max |angle| after 3 s, p95 (rad)",
         "rms_g_err_p95": "RMS ||g - ghat||, p95 (N m)", "rms_torque_mean": "RMS ||u|| (N m)",
         "saturated_fraction": "time in saturation"}


def _fmt(v: float, col: str) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if col in ("diverged", "saturated_fraction"):
        return f"{100 * v:.1f} %"
    return f"{v:.4g}"


def _markdown(rows: list[dict], meta: dict) -> str:
    lines = [f"# Robustness of {meta['scenario']}: one idealisation removed at a time", "",
             f"{meta['runs']} runs per row and observer (seed {meta['seed']}, common random "
             f"numbers), {meta['horizon']:g} s each; controller {meta['controller']}. "
             f"Metrics over the runs that did not diverge; \"after 3 s\": from "
             f"{meta['after']:g} s on.", "",
             "| row | observer | " + " | ".join(_HEAD[c] for c in COLUMNS) + " |",
             "|---|---|" + "---|" * len(COLUMNS)]
    for r in rows:
        lines.append(f"| {r['row']} | {r['observer']} | "
                     + " | ".join(_fmt(r[c], c) for c in COLUMNS) + " |")
    return "\n".join(lines) + "\n"


def _figure(rows: list[dict], meta: dict) -> bytes:
    from matplotlib.figure import Figure

    labels = [lb for lb, _ in ROWS]
    fig = Figure(figsize=(11, 5.5), layout="constrained")
    ax = fig.add_subplot()
    width = 0.8 / len(OBSERVER_LAWS)
    xs = np.arange(len(labels))
    for j, (obs, _) in enumerate(OBSERVER_LAWS):
        sel = {r["row"]: r for r in rows if r["observer"] == obs}
        mean = [sel[lb]["max_angle_after_3s_mean"] if lb in sel else np.nan for lb in labels]
        p95 = [sel[lb]["max_angle_after_3s_p95"] if lb in sel else np.nan for lb in labels]
        pos = xs - 0.4 + (j + 0.5) * width
        bars = ax.bar(pos, mean, width, label=f"{obs}: mean")
        ax.scatter(pos, p95, marker="_", s=200, color=bars.patches[0].get_facecolor()
                   if bars.patches else "k", zorder=3,
                   label=f"{obs}: 95th percentile")
    ax.set_xticks(xs, labels, rotation=30, ha="right")
    ax.set_yscale("log")
    ax.set_ylabel("max |angle - set-point| after 3 s (rad)")
    ax.set_xlabel("idealisation removed (one at a time, then all at once)")
    ax.set_title(f"Robustness of {meta['scenario']} with {meta['controller']}: "
                 f"{meta['runs']} runs per bar, seed {meta['seed']}")
    ax.grid(True, axis="y", which="both", alpha=0.3)
    ax.legend(ncols=3, fontsize=8)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    return buf.getvalue()


def write_robustness(rows: list[dict], out: Path, meta: dict) -> None:
    """robustness.csv, robustness.md, robustness.png into ``out`` (atomically)."""
    with staged_dir(Path(out)) as tmp:
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(["row", "observer", "runs", *COLUMNS])
        for r in rows:
            w.writerow([r["row"], r["observer"], r["runs"], *(repr(float(r[c]))
                                                              for c in COLUMNS)])
        atomic_write_text(tmp / "robustness.csv", buf.getvalue())
        atomic_write_text(tmp / "robustness.md", _markdown(rows, meta))
        atomic_write_bytes(tmp / "robustness.png", _figure(rows, meta))
