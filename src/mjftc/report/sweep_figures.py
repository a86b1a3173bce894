"""The figure of a parameter sweep, from its ``summary.json``: chosen metrics over the swept
values.

One swept key (or a zipped sweep, drawn over its first key): per metric, the points' mean
as a line with markers and the 95 % confidence interval of the mean as a band. Two keys: per
metric, a heatmap of the mean over the grid (colour bar in the metric's unit; failed points
blank and marked x). More keys: the mean with its CI per point index. Each figure is its
own :class:`~matplotlib.figure.Figure` (no pyplot, no backend switch); ``mjftc sweep``
writes ``figures/sweep.png``, ``mjftc report`` draws the same figure as SVG.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..io import atomic_write_bytes

__all__ = ["DEFAULT_METRICS", "metric_unit", "sweep_figure", "write_sweep_figures",
           "metric_series", "check_metrics", "run_sweep_with_figures"]

#: drawn when the command names none: the integrated squared estimation error (stochastic
#: stability, Def. 1) and the RMS tracking error
DEFAULT_METRICS = ("ise_e", "tracking_error.rms")


def metric_unit(name: str, system) -> str:
    """The unit of a campaign metric of ``system`` (``-`` where none is given)."""
    from .labels import common_unit, squared

    if system is None:
        return "-"
    su = dict(zip(system.state_names, system.state_units, strict=True))
    k = len(system.state_names) // 2
    if name == "ise_e":
        u = common_unit(list(system.state_units) + list(system.fault_units))
        return "s" if u == "-" else "(state units)² s" if "|" in u else f"{squared(u)} s"
    if name == "switches" or name.endswith("settling_time"):
        return "-" if name == "switches" else "s"
    parts = name.split(".")
    if parts[0] == "states" and len(parts) > 1:
        return su.get(parts[1], "") or "-"
    if parts[0] == "tracking_error":
        return common_unit(system.state_units[:k])
    if parts[0] == "state_estimation_error":
        return common_unit(system.state_units)
    if parts[0] == "fault_estimation_error":
        return common_unit(system.fault_units)
    if parts[0] == "control":
        return common_unit(system.input_units)
    return "-"


def _stats(row: dict, name: str) -> dict | None:
    if row.get("status") == "failed":
        return None
    if name in ("ise_e", "switches"):
        return row.get(name)
    return row.get("metrics", {}).get(name)


def check_metrics(summary: dict, names) -> list[str]:
    """``names`` that the sweep's points have (UsageError naming an unknown one)."""
    import difflib

    from ..errors import UsageError

    have = ["ise_e", "switches"]
    for r in summary["points"]:
        if "metrics" in r:
            have += list(r["metrics"])
            break
    for n in names:
        if n not in have:
            near = difflib.get_close_matches(n, have, n=1, cutoff=0.5)
            hint = f"did you mean {near[0]!r}? " if near else ""
            raise UsageError(f"metric={n!r}: not a metric of this sweep; {hint}metrics: "
                             + ", ".join(have[:12]) + ", ...")
    return list(names)


def metric_series(summary: dict, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(mean, ci95 low, ci95 high) of metric ``name`` over the points, shaped as the grid
    (NaN for a failed point or a metric without finite values)."""
    shape = tuple(summary["shape"])
    m, lo, hi = (np.full(len(summary["points"]), np.nan) for _ in range(3))
    for r in summary["points"]:
        s = _stats(r, name)
        if s and s.get("mean") is not None:
            m[r["index"]] = s["mean"]
            if s.get("ci95"):
                lo[r["index"]], hi[r["index"]] = s["ci95"]
    return m.reshape(shape), lo.reshape(shape), hi.reshape(shape)


def _label(name: str, unit: str) -> str:
    from .labels import label

    return label("int ||e||^2 dt" if name == "ise_e" else name, unit)


def sweep_figure(summary: dict, metrics=DEFAULT_METRICS, system=None):
    """The figure of ``metrics`` over the sweep (module docstring)."""
    from matplotlib.figure import Figure

    keys, shape = summary["keys"], tuple(summary["shape"])
    pts = summary["points"]
    n = summary["runs"]
    nm = len(metrics)
    heat = not summary["zip"] and len(keys) == 2
    wide = heat and nm > 1
    fig = Figure(figsize=(6.2 * nm if wide else 7, 4.6 if wide else 2.9 * nm + 0.9))
    axs = fig.subplots(1, nm, squeeze=False)[0] if wide else fig.subplots(nm, 1,
                                                                           squeeze=False)[:, 0]
    failed = [r["index"] for r in pts if r.get("status") == "failed"]
    for ax, name in zip(axs, metrics, strict=True):
        unit = metric_unit(name, system)
        m, lo, hi = metric_series(summary, name)
        if heat:
            x = np.asarray([r["values"][keys[1]] for r in pts[:shape[1]]])
            y = np.asarray([pts[i * shape[1]]["values"][keys[0]] for i in range(shape[0])])
            # a mesh of vector cells rather than an image (imshow): the SVG of two
            # heatmaps then holds no two images of one id
            im = ax.pcolormesh(_edges(x), _edges(y), m, cmap="viridis", shading="flat")
            ax.set_xticks(x if x.size <= 12 else x[:: max(1, x.size // 8)])
            ax.set_yticks(y if y.size <= 12 else y[:: max(1, y.size // 8)])
            ax.set_xlabel(_key_label(summary, keys[1]))
            ax.set_ylabel(_key_label(summary, keys[0]))
            cb = fig.colorbar(im, ax=ax)
            cb.set_label(f"mean {_label(name, unit)}")
            for i in failed:
                a, b = np.unravel_index(i, shape)
                ax.plot(x[b], y[a], "rx", ms=10, label="failed point" if i == failed[0]
                        else None)
            if failed:
                ax.legend(fontsize=8, loc="upper right")
            ax.set_title(f"{name}: mean over {n} runs per point", fontsize=10)
            continue
        if len(keys) == 1 or summary["zip"]:
            x = np.asarray([r["values"][keys[0]] for r in pts])
            xl = _key_label(summary, keys[0]) + ("" if len(keys) == 1 else
                            f" (zipped with {', '.join(keys[1:])})")
            m, lo, hi = m.ravel(), lo.ravel(), hi.ravel()
        else:
            x, xl = np.arange(len(pts)), "point (index of summary.json's points)"
            m, lo, hi = m.ravel(), lo.ravel(), hi.ravel()
        ax.fill_between(x, lo, hi, alpha=0.3, label="95 % CI of the mean")
        ax.plot(x, m, "o-", lw=1.2, ms=4, label=f"mean over {n} runs")
        if failed:
            ax.plot(x[failed], np.full(len(failed), np.nanmin(m) if np.isfinite(m).any()
                                       else 0.0), "rx", ms=9, label="failed point")
        if len(keys) == 1 and x.size > 2 and np.all(x > 0) and x.max() / x.min() > 50:
            ax.set_xscale("log")
        ax.set_xlabel(xl)
        ax.set_ylabel(f"mean {_label(name, unit)}")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    what = " x ".join(keys) if not summary["zip"] else ", ".join(keys) + " (zipped)"
    fig.suptitle(f"Sweep of {what} on scenario {summary.get('scenario')!r}\n"
                 f"{len(pts)} points x {n} runs (common random numbers)", fontsize=10)
    if wide:
        fig.subplots_adjust(left=0.07, right=0.97, top=0.82, bottom=0.13, wspace=0.3)
    else:
        h = 2.9 * nm + 0.9
        fig.subplots_adjust(left=0.14, right=0.97, top=1 - 0.75 / h, bottom=0.55 / h,
                            hspace=0.45)
    return fig


def _key_label(summary: dict, key: str) -> str:
    from .labels import label

    return label(key, summary.get("units", {}).get(key, "-"))


def _edges(v: np.ndarray) -> np.ndarray:
    """Cell edges around the values ``v`` (midpoints; half a step beyond the ends)."""
    if v.size == 1:
        return np.array([v[0] - 0.5, v[0] + 0.5])
    mid = (v[1:] + v[:-1]) / 2
    return np.r_[v[0] - (mid[0] - v[0]), mid, v[-1] + (v[-1] - mid[-1])]


def sweep_system(out: Path):
    """The system of the sweep's base scenario (names and units), None if unreadable."""
    import tomllib
    import zarr

    from ..campaign import sweep_store as ss
    from ..scenario.assemble import build_system
    from ..scenario.schema import scenario_from_dict

    try:
        grp = zarr.open_group(str(Path(out) / ss.STORE_NAME), mode="r", zarr_format=3)
        sc = scenario_from_dict(tomllib.loads(grp.attrs["scenario_toml"]), "sweep scenario")
        return build_system(sc)
    except Exception:  # noqa: BLE001 - a figure with generic units rather than none
        return None


def write_sweep_figures(out: Path, summary: dict, metrics=DEFAULT_METRICS) -> list[Path]:
    """``out/figures/sweep.png`` (atomic; derived from summary.json like it)."""
    import io

    out = Path(out)
    fig = sweep_figure(summary, check_metrics(summary, metrics), sweep_system(out))
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    path = out / "figures" / "sweep.png"
    atomic_write_bytes(path, buf.getvalue(), durable=False)
    return [path]


def run_sweep_with_figures(scenario, out: Path, *, metrics=DEFAULT_METRICS, on_plan=None,
                           **kw) -> dict:
    """:func:`mjftc.campaign.sweep.run_sweep` (same arguments), the metric names checked
    against the points' before anything is written, then :func:`write_sweep_figures`."""
    from ..campaign.sweep import run_sweep
    from ..errors import UsageError

    def check(plan):
        have = ("ise_e", "switches", *plan.layout.metric_names)
        for name in metrics:
            if name not in have:
                import difflib

                near = difflib.get_close_matches(name, have, n=1, cutoff=0.5)
                hint = f"did you mean {near[0]!r}? " if near else ""
                raise UsageError(f"metric={name!r}: not a metric of this scenario; {hint}"
                                 f"metrics: {', '.join(have)}")
        if on_plan is not None:
            on_plan(plan)

    summary = run_sweep(scenario, out, on_plan=check, figure_metrics=tuple(metrics), **kw)
    write_sweep_figures(out, summary, metrics)
    return summary
