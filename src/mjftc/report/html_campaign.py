"""The page of a Monte Carlo campaign directory (``mjftc montecarlo --out``): statistics with
their 95 % confidence intervals, mode occupancy, the exact second moment where it applies,
the percentile-band figures, the scenario and its gains' certificate.

Only committed chunks count (the ledger is the commit record). A campaign that did not
finish gets its committed runs summarised afresh (:func:`mjftc.campaign.summary.
compute_summary`, nothing written) under a prominent PARTIAL notice.
"""

from __future__ import annotations

from pathlib import Path

import tomllib

from ..campaign import storage as st
from .html_figures import campaign_svgs, figure_html, inline_svg
from .html_page import Section, esc, fmt, table
from .html_read import damaged_store, read_json, reading, resume_fix, unreadable
from .html_sections import STATS_COLS, certificate_block, scenario_block, stats_rows

__all__ = ["campaign_sections"]


def _ledger(d: Path) -> st.Ledger:
    p = d / st.LEDGER_NAME
    if not p.is_file():
        raise unreadable(p, "missing: the campaign's commit record")
    try:
        return st.open_ledger(d)
    except Exception:  # noqa: BLE001
        raise unreadable(p, f"not a ledger of format {st.FORMAT}") from None


def _attrs(d: Path) -> dict:
    import zarr

    with reading(d / st.STORE_NAME):
        grp = zarr.open_group(str(d / st.STORE_NAME), mode="r", zarr_format=3)
        attrs = dict(grp.attrs)
        attrs["scenario_toml"]  # noqa: B018 - KeyError names what is missing
        return attrs


def _committed_runs(led: st.Ledger) -> int:
    return sum(led.layout.bounds(c)[1] - led.layout.bounds(c)[0] for c in led.completed)


def campaign_sections(d: Path, Rendered):
    from ..scenario.assemble import build_problem
    from ..scenario.schema import scenario_from_dict

    d = Path(d)
    led = _ledger(d)
    attrs = _attrs(d)
    lay = led.layout
    with reading(d / st.STORE_NAME):
        sc = scenario_from_dict(tomllib.loads(attrs["scenario_toml"]), "campaign scenario")
        pb = build_problem(sc)
    n = _committed_runs(led)
    partial = not led.complete
    cmd = attrs.get("command")
    again = (cmd if "--resume" in cmd.split() else f"{cmd} --resume") if cmd else \
        f"mjftc montecarlo SCENARIO --runs {lay.n_runs} --out {d} --resume"
    fix = resume_fix(cmd, again)
    summary = None
    if n:
        sp = d / "summary.json"
        if not partial and sp.exists():
            summary = read_json(sp)
            if not isinstance(summary, dict) or summary.get("runs_completed") != n:
                summary = None  # stale (a resume killed before its summary): recompute
        if summary is None:
            from ..campaign.summary import compute_summary

            # the statistics come from the store: the files the ledger vouches for must be
            # there (else NaN runs would be summarised as if committed)
            damaged = st.verify(d, led)
            if damaged:
                raise damaged_store(d / st.STORE_NAME, [f"chunk {c}" for c in damaged], fix)
            with reading(d / st.STORE_NAME, fix):
                summary = compute_summary(d, problem=pb)
    banner = ""
    if partial:
        banner = (f'<div class="partial" id="partial" role="alert"><strong>PARTIAL</strong> '
                  f"&nbsp;This campaign did not finish: {len(led.completed)} of {lay.n_chunks} "
                  f"chunks committed ({n} of {lay.n_runs} runs). Every number and figure on "
                  "this page is from the committed runs only. Complete it with "
                  f"<code>{esc(again)}</code> (run where it first ran).</div>")
    name = attrs.get("scenario_name", sc.name)
    title = (f"mjftc montecarlo: scenario {name!r}, seed {led.seed}, "
             f"{n} of {lay.n_runs} runs" + (" (PARTIAL)" if partial else ""))
    secs = []
    if summary is not None:
        secs += [Section("statistics", "statistics over runs", _statistics(summary, lay, led)),
                 Section("occupancy", "mode occupancy and mean-square error",
                         _occupancy(summary)),
                 Section("figures", "figures", _figures(d, summary))]
    else:
        secs.append(Section("statistics", "statistics over runs",
                            "<p>No chunk is committed yet: no statistics.</p>"))
    secs += [Section("scenario", "scenario", scenario_block(attrs["scenario_toml"], name)),
             Section("gains", "observer gains and certificate",
                     certificate_block(pb.system, pb.gains, pb.Ts, "certificate"))]
    prov = {"mjftc_version": attrs.get("mjftc_version"), "command": attrs.get("command"),
            "seed": led.seed, "scenario_hash": led.scenario_hash, "scenario": name}
    extra = [("runs", esc(f"{n} committed of {lay.n_runs} ({len(led.completed)} of "
                          f"{lay.n_chunks} chunks of {lay.chunk})"
                          + (" PARTIAL" if partial else "")))]
    return Rendered(title, prov, secs, partial=banner, extra_header=extra)


def _ci(s: dict) -> str:
    ci = s.get("ci95")
    return "—" if not ci else f"[{fmt(ci[0])}, {fmt(ci[1])}]"


def _statistics(s: dict, lay, led) -> str:
    ie, sw, dv = s["ise_e"], s["switches"], s["diverged"]
    rows = [["runs committed", f"{s['runs_completed']} of {s['runs']}"],
            ["chunks committed", f"{len(led.completed)} of {lay.n_chunks}"],
            ["diverged", f"{dv['count']} ({fmt(dv['fraction'])} of the runs)"],
            ["E ∫‖e‖² dt [s] (Def. 1), mean and 95 % CI", f"{fmt(ie['mean'])} {_ci(ie)}"],
            ["mode switches per run, mean and 95 % CI", f"{fmt(sw['mean'])} {_ci(sw)}"],
            ["horizon [s]", fmt(s.get("horizon"))],
            ["record step [s]", fmt(s.get("record_step"))]]
    return (table("campaign-overview", ["quantity", "value"], rows, caption="the campaign")
            + f'<p class="note">{esc(s.get("statistics", ""))}. {esc(s.get("metrics_grid", ""))}.'
              "</p>"
            + table("campaign-statistics", STATS_COLS, stats_rows(s["metrics"]),
                    caption="per-run metrics (mjftc.analysis.metrics) over the committed runs"))


def _occupancy(s: dict) -> str:
    oc = s["occupancy"]
    lo, hi = oc["time_fraction_ci95"]
    rows = [[m, oc["time_fraction_mean"][i], lo[i], hi[i], oc["expected_time_fraction"][i],
             oc["stationary"][i], oc["z_score"][i]] for i, m in enumerate(oc["modes"])]
    tab = table("occupancy", ["mode", "time fraction (runs)", "95 % CI low", "95 % CI high",
                              "expected (p0 expm(Pi t))", "stationary", "z"], rows,
                caption="fraction of [0, T] in each mode: runs against the chain's law")
    ex = s["exact_second_moment"]
    if ex.get("available"):
        applies = ex.get("applies")
        txt = (f"Exact second moment (moment equations) against the Monte Carlo mean of "
               f"‖e(t)‖²: largest difference {fmt(ex.get('max_abs_difference'))} "
               f"({fmt(ex.get('max_difference_over_max_exact'))} of the largest exact value); "
               f"exact inside the pointwise 95 % CI at "
               f"{fmt(100 * ex.get('fraction_of_times_exact_inside_ci95', float('nan')))} % "
               "of the times. ")
        if isinstance(applies, dict):
            txt += ("It applies exactly: " if applies.get("exactly") else
                    "It does not apply exactly: ") + str(applies.get("why", ""))
        elif applies is not None:
            txt += f"Applies exactly: {fmt(applies)}."
    else:
        txt = str(ex.get("note", "no exact second moment"))
    return tab + f"<p>{esc(txt)}</p>"


def _figures(d: Path, s: dict) -> str:
    caps = {"attitude_bands": "5-50-95 % percentile bands of x1 over runs",
            "error_bands": "estimation error: percentile bands and E‖e‖² with its 95 % CI",
            "ise_histogram": "∫‖e‖² dt over the committed runs",
            "mode_occupancy": "mode occupancy against the chain's law"}
    with reading(d / st.STORE_NAME):
        svgs = campaign_svgs(d, s)
    return "".join(figure_html(inline_svg(svg, f"mc{i}-", caps[name]), caps[name], name)
                   for i, (name, svg) in enumerate(svgs))
