"""The page of a parameter sweep directory (``mjftc sweep --out``): every point's values,
status and chosen metrics with 95 % confidence intervals, the sweep's figure (line and CI
band, or heatmap), every point's full statistics, the base scenario.

Only committed (point, chunk) pairs count (the ledger is the commit record). A sweep that
did not finish is summarised afresh from them (nothing written) under a PARTIAL notice.
"""

from __future__ import annotations

from pathlib import Path

from ..campaign import sweep_store as ss
from .html_figures import figure_html, inline_svg, svg_text
from .html_page import Section, details, esc, fmt, table
from .html_read import damaged_store, read_json, reading, resume_fix, unreadable
from .html_sections import STATS_COLS, scenario_block, stats_rows

__all__ = ["is_sweep", "render_sweep"]


def is_sweep(d: Path) -> bool:
    return (d / ss.STORE_NAME).is_dir()


def _summary(d: Path, led: ss.SweepLedger) -> tuple[dict, bool]:
    """(summary, partial): summary.json when the sweep is complete and it is current, else
    recomputed from the committed chunks."""
    sp = d / "summary.json"
    if led.complete and sp.exists():
        s = read_json(sp)
        if isinstance(s, dict) and s.get("kind") == "sweep" and s.get("complete"):
            return s, False
    import zarr

    from ..campaign.sweep import plan_from_store, summarize_sweep

    with reading(d / ss.STORE_NAME):
        grp = zarr.open_group(str(d / ss.STORE_NAME), mode="r", zarr_format=3)
        attrs = dict(grp.attrs)
    fix = resume_fix(attrs.get("command"), f"mjftc sweep SCENARIO --set ... --runs "
                                           f"{led.layout.n_runs} --out {d} --resume")
    # the statistics come from the store: the files the ledger vouches for must be there
    damaged = ss.verify(d, led)
    if damaged:
        raise damaged_store(d / ss.STORE_NAME, [f"point {p} chunk {c}" for p, c in damaged],
                            fix)
    with reading(d / ss.STORE_NAME, fix):
        plan = plan_from_store(d, led, attrs)
        return summarize_sweep(d, plan, led, grp, write=False), not led.complete


def _ci(s: dict | None) -> str:
    if not s or s.get("mean") is None:
        return "—"
    ci = s.get("ci95")
    return fmt(s["mean"]) + ("" if not ci else f" [{fmt(ci[0])}, {fmt(ci[1])}]")


def _stat(row: dict, name: str):
    return row.get(name) if name in ("ise_e", "switches") else row.get("metrics", {}).get(name)


def render_sweep(d: Path):
    from .html import Rendered
    from .sweep_figures import DEFAULT_METRICS, check_metrics, metric_unit, sweep_figure

    d = Path(d)
    try:
        led = ss.open_sweep_ledger(d)
    except Exception as exc:  # noqa: BLE001
        raise unreadable(d / ss.LEDGER_NAME, exc) from None
    s, partial = _summary(d, led)
    keys, pts = s["keys"], s["points"]
    with reading(d / ss.STORE_NAME):
        import zarr

        attrs = dict(zarr.open_group(str(d / ss.STORE_NAME), mode="r", zarr_format=3).attrs)
    names = [m for m in (s.get("figure_metrics") or DEFAULT_METRICS)]
    names = check_metrics(s, names) if any("metrics" in r for r in pts) else []
    from .sweep_figures import sweep_system

    system = sweep_system(d)
    cols = ["point", *keys, "status", "runs", *[f"{m} [{metric_unit(m, system)}]: mean "
                                               "[95 % CI]" for m in names], "reason"]
    rows = [[r["index"], *[r["values"][k] for k in keys], r["status"], r.get("runs_completed"),
             *[_ci(_stat(r, m)) for m in names], r.get("reason", "")] for r in pts]
    overview = table("sweep-points", cols, rows,
                     caption=f"{len(pts)} points x {s['runs']} runs on common random numbers")
    overview += f'<p class="note">{esc(s.get("statistics", ""))}.</p>'
    secs = [Section("points", "points of the sweep", overview)]
    if names:
        # one figure per metric, each its own SVG (two colour bars of one figure are two
        # images of one id)
        line = len(keys) == 1 or s["zip"]
        figs = []
        for i, m in enumerate(names):
            cap = (f"mean {m} over the points with its 95 % CI" if line
                   else f"mean {m} over the grid")
            figs.append(figure_html(inline_svg(svg_text(sweep_figure(s, [m], system)),
                                               f"sw{i}-", cap), cap, f"sweep-{i}"))
        secs.append(Section("figures", "figures", "".join(figs)))
    per = "".join(
        details(f"point {r['index']}: " + ", ".join(f"{k} = {r['values'][k]:g}" for k in keys)
                + f" ({r['status']})",
                table(f"point-{r['index']}", STATS_COLS, stats_rows(r["metrics"]),
                      caption="per-run metrics over the point's committed runs"))
        for r in pts if "metrics" in r)
    if per:
        secs.append(Section("statistics", "statistics of every point", per))
    secs.append(Section("scenario", "base scenario",
                        scenario_block(attrs.get("scenario_toml", ""), s.get("scenario"))))
    done = len(led.completed)
    total = sum(led.layout.n_chunks for p in range(led.n_points) if p not in led.failed)
    banner = ""
    if partial:
        cmd = attrs.get("command")
        again = (cmd if cmd and "--resume" in cmd.split() else f"{cmd} --resume") if cmd \
            else f"mjftc sweep SCENARIO ... --out {d} --resume"
        banner = (f'<div class="partial" id="partial" role="alert"><strong>PARTIAL</strong> '
                  f"&nbsp;This sweep did not finish: {done} of {total} point chunks "
                  "committed. Every number and figure on this page is from the committed "
                  f"runs only. Complete it with <code>{esc(again)}</code>.</div>")
    what = " x ".join(keys) if not s["zip"] else ", ".join(keys) + " (zipped)"
    title = (f"mjftc sweep: {what} on scenario {s.get('scenario')!r}, seed {s['seed']}, "
             f"{len(pts)} points x {s['runs']} runs" + (" (PARTIAL)" if partial else ""))
    prov = {"mjftc_version": attrs.get("mjftc_version"), "command": attrs.get("command"),
            "seed": s["seed"], "scenario_hash": s["scenario_hash"],
            "scenario": s.get("scenario")}
    extra = [("points", esc(f"{len(pts)} ({s['n_failed']} failed); {done} of {total} point "
                            f"chunks committed" + (" PARTIAL" if partial else "")))]
    return Rendered(title, prov, secs, partial=banner, extra_header=extra)
