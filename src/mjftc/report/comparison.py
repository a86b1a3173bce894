"""The files of a comparison: ``comparison.csv``, ``comparison.md``, ``summary.md`` and the
overlay figures (columns and definitions: :mod:`mjftc.analysis.comparison`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from ..analysis.claims import Claim
from ..analysis.comparison import Variant
from ..analysis.tuning import _rule_text
from ..io import atomic_write_text
from .figures import fig_estimates, fig_modes, fig_states, save
from .labels import common_unit, half_title, per_s, squared, times_s
from .run_files import write_run_files

__all__ = ["comparison_csv", "comparison_md", "summary_md", "comparison_figures",
           "write_comparison"]


def _fmt(v, spec=".4g"):
    if v is None:
        return ""
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, (int, float)):
        return format(v, spec)
    return str(v)


def _fault_name(v0, c: int) -> str:
    """Fault channel ``c`` (1-based) by the system's name (``g1``.. when unnamed)."""
    res = getattr(v0, "result", None)
    names = res.problem.system.fault_names if res is not None else ()
    return names[c - 1] if 0 < c <= len(names) else f"g{c}"


def _units(v0) -> dict[str, str]:
    """Units of the table's quantities from the system: ``g`` the fault channels', ``x1``
    the tracked (first-half) states', ``u`` the inputs'."""
    res = getattr(v0, "result", None)
    if res is None:  # pragma: no cover - a Variant always carries its result
        return {"g": "-", "x1": "-", "u": "-"}
    sysm, k = res.problem.system, res.problem.second_order.k
    return {"g": common_unit(sysm.fault_units), "x1": common_unit(sysm.state_units[:k]),
            "u": common_unit(sysm.input_units)}


def _rows(variants: Sequence[Variant]) -> tuple[list[str], list[list]]:
    v0 = variants[0]
    onsets = v0.metrics["onsets"]
    names = list(v0.metrics["settle"])
    cols = ["variant", "observer", "controller", "tuning", "diverged"]
    for t0 in onsets:
        cols.append(f"resp_{t0:g}s")
        cols += [f"resp_{t0:g}s_{_fault_name(v0, c)}"
                 for c in v0.metrics["response"][t0]["per_channel"]]
    cols += ["switch_est_peak", "ss_est_rms", "ss_est_rel"]
    cols += [f"settle_{n}" for n in names] + ["settle_max"] + [f"overshoot_{n}" for n in names]
    cols += ["z1_late_max", "iae", "ise", "energy", "u_peak", "chattering", "chattering_net",
             "hf_share"]
    rows = []
    for v in variants:
        m = v.metrics
        row = [v.label, v.observer, v.controller, v.tuning, m["diverged"]]
        for t0 in onsets:
            r = m["response"].get(t0, {"worst": None, "per_channel": {}})
            row.append(r["worst"])
            row += [r["per_channel"].get(c) for c in v0.metrics["response"][t0]["per_channel"]]
        row += [m["switch_est_peak"], m["ss_est_rms"], m["ss_est_rel"]]
        row += [m["settle"][n] for n in names] + [m["settle_max"]]
        row += [m["overshoot"][n] for n in names]
        row += [m[kk] for kk in ("z1_late_max", "iae", "ise", "energy", "u_peak", "chattering",
                                 "chattering_net")]
        row.append(m.get("hf_share"))
        rows.append(row)
    return cols, rows


def comparison_csv(variants: Sequence[Variant]) -> str:
    """``comparison.csv`` text: one row per variant (columns in the module docstring)."""
    import csv
    import io

    cols, rows = _rows(variants)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for row in rows:
        w.writerow([_fmt(x, ".10g") for x in row])
    return buf.getvalue()


def comparison_md(variants: Sequence[Variant], title: str = "Comparison") -> str:
    """``comparison.md``: the tuning rule and the table (empty cell = never / not defined)."""
    cols, rows = _rows(variants)
    v0 = variants[0]
    sc = v0.scenario
    un = _units(v0)
    gu, xu, uu = un["g"], un["x1"], un["u"]
    lines = [f"# {title}", "",
             f"Scenario `{sc.name}`, seed {v0.metrics['seed']}, "
             f"horizon {v0.metrics['horizon']:g} s;"
             f" every variant on the identical mode path ({v0.result.paths[0].n_switches} "
             "switches), signals and initial state.", "", _rule_text(variants), "",
             "Columns: `resp_<t>s` estimation response time after the fault onset at t (worst "
             "channel; 10 % of the segment's amplitude, staying until the next onset or mode "
             "switch) "
             f"[s]; `switch_est_peak` max |g_c - ghat_c| within 0.1 s after a mode switch [{gu}]; "
             f"`ss_est_rms` RMS ||g - ghat|| over the last 70 % [{gu}] (`_rel`: / RMS ||g||); "
             f"`settle_*` settling time into ±{v0.metrics['settle_band']:g} {xu} [s] (empty: "
             "never); `overshoot_*` fraction of the initial error; `z1_late_max` max |z1_a| "
             f"over axes and the last 70 % [{xu}]; `iae` [{times_s(xu)}], "
             f"`ise` [{times_s(squared(xu))}]; "
             "`energy` ∫||u||² dt "
             f"[{times_s(squared(uu))}]; `u_peak` [{uu}]; `chattering` TV(u)/s, "
             f"`chattering_net` TV(u + f)/s "
             f"[{per_s(uu)}]; `hf_share` share of u's fluctuation energy above 50 Hz. "
             "Definitions: `mjftc.analysis.comparison` docstring.", ""]
    lines.append("| " + " | ".join(cols) + " |")
    lines.append("|" + "---|" * len(cols))
    for row in rows:
        lines.append("| " + " | ".join(_fmt(x) for x in row) + " |")
    return "\n".join(lines) + "\n"


def summary_md(claims: Sequence[Claim], seed: int, extra: str = "") -> str:
    """``summary.md``: one line per claim with verdict and numbers."""
    lines = ["# Section 4 claims against our measurements", "",
             f"All numbers are computed from the runs of this directory (seed {seed}, one "
             "mode path shared by every variant); definitions in `comparison.md`.", ""]
    if extra:
        lines += [extra, ""]
    lines += ["| claim (Section 4) | verdict | measured |", "|---|---|---|"]
    for c in claims:
        lines.append(f"| {c.quote} | **{c.verdict}** | {c.evidence} |")
    return "\n".join(lines) + "\n"


def _pick(variants, observer=None, controller=None):
    return [v for v in variants if (observer is None or v.observer == observer)
            and (controller is None or v.controller == controller)]


def comparison_figures(variants: Sequence[Variant], outdir: Path) -> list[Path]:
    """Overlays: estimates of every observer (first controller), states of every controller
    (first observer), and the mode path."""
    outdir = Path(outdir)
    v0 = variants[0]
    ctl0 = "nftsm" if _pick(variants, controller="nftsm") else v0.controller
    obs0 = "fafe" if _pick(variants, observer="fafe") else v0.observer
    ests = [(v.label, v.result, 0) for v in _pick(variants, controller=ctl0)]
    sts = [(v.label, v.result, 0) for v in _pick(variants, observer=obs0)]
    return [
        save(fig_modes([(v0.label, v0.result, 0)], title="Mode path r(t) shared by all variants"),
             outdir / "modes.png"),
        save(fig_estimates(ests, title=f"Fault/disturbance estimates by observer ({ctl0})"),
             outdir / "estimates.png"),
        save(fig_states(sts, "x1", half_title(
            v0.result, "x1", f"Attitude by controller ({obs0} observer)",
            suffix=f" by controller ({obs0} observer)")), outdir / "attitude.png"),
        save(fig_states(sts, "x2", half_title(
            v0.result, "x2", f"Angular rates by controller ({obs0} observer)",
            suffix=f" by controller ({obs0} observer)")), outdir / "rates.png"),
    ]


def write_comparison(variants: Sequence[Variant], out: Path, *, figures: bool = True,
                     trajectories: bool = True, title: str = "Comparison") -> None:
    """Write per-variant directories, comparison.csv, comparison.md and overlay figures into
    ``out`` (an existing, staged directory)."""
    out = Path(out)
    if trajectories:
        for v in variants:
            write_run_files(v.result, out / v.label, figures=False)
    atomic_write_text(out / "comparison.csv", comparison_csv(variants))
    atomic_write_text(out / "comparison.md", comparison_md(variants, title=title))
    if figures:
        comparison_figures(variants, out / "figures")
