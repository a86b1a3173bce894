"""The parts of a ``mjftc report`` page, each from the files of a result directory: the
scenario, the gains with their certificate (``mjftc verify``'s :func:`~mjftc.design.certify.
certify`), a run's metrics and figures, comparison tables, the claims of Section 4, and a
campaign's statistics and figures."""

from __future__ import annotations

from pathlib import Path

from .html_figures import (
    BUCKETS,
    figure_html,
    inline_svg,
    svg_estimates,
    svg_modes,
    svg_states,
    trace_from_table,
)
from .html_page import (
    details,
    esc,
    fmt,
    md_inline,
    md_paragraphs,
    pre,
    table,
    verdict_badge,
)
from .html_read import read_csv, read_json, read_scenario, read_text, reading

__all__ = ["RunDir", "scenario_block", "certificate_block", "run_certificate",
           "metrics_block", "run_figures", "comparison_block", "claims_block", "read_claims",
           "svg_files_block", "stats_rows", "STATS_COLS", "NOT_RECORDED"]

NOT_RECORDED = "not recorded (written by an mjftc that did not record it)"

#: top-level keys of metrics.json that are not metrics (the header shows them)
_HEADER_KEYS = {"mjftc_version", "command", "scenario_hash", "scenario", "seed", "run"}


class RunDir:
    """A run directory (``simulate --out``, ``reproduce``'s ``paper/``, a compare variant):
    scenario.toml, gains.json, metrics.json, trajectory.csv, read on first use."""

    def __init__(self, d: Path):
        self.d = Path(d)
        self.metrics = read_json(self.d / "metrics.json")
        if not isinstance(self.metrics, dict) or "states" not in self.metrics:
            raise _bad(self.d / "metrics.json", "not the metrics.json of an mjftc run")
        self.scenario_text = read_text(self.d / "scenario.toml")
        self.scenario = read_scenario(self.d / "scenario.toml")
        from ..scenario.assemble import build_system

        with reading(self.d / "scenario.toml"):
            self.system = build_system(self.scenario)
        self.label = self.d.name  # a compare variant's directory is named by its label

    @property
    def k(self) -> int:
        return self.system.n // 2

    def trace(self, label: str):
        cols, tab = read_csv(self.d / "trajectory.csv")
        with reading(self.d / "trajectory.csv"):
            return trace_from_table(label, cols, tab, self.system.n, self.system.r)

    def provenance(self) -> dict:
        m = self.metrics
        return {"mjftc_version": m.get("mjftc_version"), "command": m.get("command"),
                "seed": m.get("seed"), "scenario_hash": m.get("scenario_hash"),
                "scenario": m.get("scenario")}


def _bad(path: Path, why: str):
    from .html_read import unreadable

    return unreadable(path, why)


def scenario_block(text: str, name: str, open_: bool = False) -> str:
    """The scenario TOML, collapsible."""
    return details(f"scenario {name!r} (TOML, every default written out)", pre(text, "toml"),
                   open_=open_)


def certificate_block(system, gains, Ts: float, tid: str, what: str = "") -> str:
    """``mjftc verify``'s table and verdict for ``gains`` (the same :func:`certify` and the
    same numbers, 4 significant digits, as its text table)."""
    from ..design.certify import certify

    cert = certify(system, gains, Ts=Ts)
    cols = ["mode", "max Re eig(A-LC)", "max Re eig(M)", "rho(sampled)", "max eig Phi",
            "|F^TQ-TC|rel"]
    rows = [[m.mode, m.acl_abscissa, m.M_abscissa, m.sampled_radius, m.phi_max_eig,
             m.equality_residual] for m in cert.modes]
    verdict = "certified" if cert.certified else "not certified"
    lines = [f"mean-square abscissa of the error dynamics: {cert.ms_abscissa:.6g} 1/s "
             f"(certified needs &lt; {-cert.ms_margin:g})"]
    if cert.Ts is not None:
        lines.append(f"sampled (Ts = {cert.Ts:g} s) mean-square spectral radius: "
                     f"{cert.sampled_ms_radius:.8g}")
    fails = "" if cert.certified else ": " + esc("; ".join(cert.failures))
    design = gains.design if isinstance(gains.design, dict) else {}
    dsum = ", ".join(f"{k} = {fmt(v)}" for k, v in design.items()
                     if isinstance(v, (int, float, str)) and not isinstance(v, bool))
    return (f"<p>{esc(what)}zeta = {gains.zeta:g}; design: {esc(dsum) or 'not recorded'}.</p>"
            + table(tid, cols, rows, caption="mjftc verify: per-mode eigenvalues and checks")
            + "".join(f"<p>{ln}</p>" for ln in lines)
            + f'<p class="cert-verdict">verdict: {verdict_badge(verdict)}{fails}</p>')


def run_certificate(run: RunDir, tid: str, what: str = "") -> str:
    from ..scenario.gains_file import load_gains

    p = run.d / "gains.json"
    with reading(p):
        g = load_gains(p, run.system)
    Ts = 1.0 / run.scenario.simulation.control_rate
    return (certificate_block(run.system, g, Ts, tid, what)
            + details("gains.json", pre(read_text(p))))


def _leaves(d: dict, prefix: str = ""):
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            yield from _leaves(v, key + ".")
        else:
            yield key, v


def metrics_block(m: dict, tid: str) -> str:
    """A run's metrics.json as three tables: the states (settling time, final value), the
    other metrics (one row per leaf) and the time in each mode."""
    st = m["states"]
    keys = list(dict.fromkeys(k for v in st.values() for k in v if k != "unit"))
    srows = [[name, v.get("unit", ""), *(v.get(k) for k in keys)] for name, v in st.items()]
    scols = ["state", "unit", *[k.replace("_", " ") + (" [s]" if k.endswith("time") else "")
                                for k in keys]]
    other = {k: v for k, v in m.items() if k not in _HEADER_KEYS | {"states", "modes"}}
    mrows = [[k, v] for k, v in _leaves(other)]
    modes = m.get("modes", {})
    tim = modes.get("time_in_mode", {})
    orows = [[i, v] for i, v in tim.items()]
    band = m.get("settle_band")
    return (table(f"{tid}-states", scols, srows,
                  caption=f"states: settling time into ±{fmt(band)} (— never) and final value")
            + table(f"{tid}-metrics", ["metric", "value"], mrows,
                    caption="metrics.json (definitions: mjftc.analysis.metrics)")
            + table(f"{tid}-modes", ["mode", "time in mode [s]"], orows,
                    caption=f"mode path: {fmt(modes.get('switches'))} switches"))


def run_figures(run: RunDir, label: str, prefix: str) -> str:
    """Figs. 5-8 of the run from its trajectory.csv (titles as the PNGs')."""
    tr = run.trace(label)
    sysm, k = run.system, run.k
    paper = _is_paper(run.scenario)
    t7 = ("Fig. 7: attitude angles" if paper
          else f"Fig. 7 layout: x1 states ({', '.join(sysm.state_names[:k])})")
    t8 = ("Fig. 8: angular rates" if paper
          else f"Fig. 8 layout: x2 states ({', '.join(sysm.state_names[k:2 * k])})")
    figs = [(svg_modes(tr, sysm.n_modes, "Fig. 5: system mode r(t)"), "mode path"),
            (svg_estimates([tr], sysm, "Fig. 6: faults/disturbance g and estimates ĝ"),
             "faults and their estimates"),
            (svg_states([tr], sysm, k, "x1", t7), "first half of the state (x1)"),
            (svg_states([tr], sysm, k, "x2", t8), "second half of the state (x2)")]
    how = (f"from {run.d.name}/trajectory.csv ({tr.t.size} samples; "
           + ("every sample drawn)" if tr.t.size <= 2 * BUCKETS else
              f"each line drawn through the minimum and maximum of {BUCKETS} buckets of "
              "consecutive samples)"))
    return "".join(figure_html(inline_svg(s, f"{prefix}{i}-", cap), f"{cap}, {how}")
                   for i, (s, cap) in enumerate(figs))


def _is_paper(sc) -> bool:
    from .labels import is_paper_plant

    return is_paper_plant(sc)


def comparison_block(d: Path, tid: str) -> tuple[str, list[str]]:
    """comparison.md's text and comparison.csv as a table; returns (html, variant labels)."""
    import csv
    import io

    p = d / "comparison.csv"
    text = read_text(p)
    with reading(p):
        rows = list(csv.reader(io.StringIO(text)))
        if len(rows) < 2 or rows[0][0] != "variant" or any(len(r) != len(rows[0])
                                                            for r in rows):
            raise ValueError("not a comparison table (header 'variant,...', equal rows)")
    cols, body = rows[0], rows[1:]

    def cell(s: str):
        if s == "":
            return None
        try:
            return float(s)
        except ValueError:
            return s

    intro = ""
    if (d / "comparison.md").exists():
        intro = md_paragraphs(read_text(d / "comparison.md"))
    vals = [[cell(x) for x in r] for r in body]
    tab = table(tid, cols, vals, caption=f"comparison.csv: {len(body)} variants on one mode "
                                         "path (— : never / not defined)", wide=True)
    # the same numbers with a column per variant: what fits a printed page
    by_metric = table(f"{tid}-by-metric", ["quantity", *[r[0] for r in body]],
                      [[c, *[v[j] for v in vals]] for j, c in enumerate(cols) if j > 0],
                      caption="comparison.csv, a column per variant")
    return (intro + tab + f'<div class="print-only">{by_metric}</div>',
            [r[0] for r in body])


def read_claims(d: Path) -> list[dict]:
    """The claims of summary.md: claims.json where reproduce wrote it, else summary.md's
    table (``| quote | **verdict** | evidence |``)."""
    if (d / "claims.json").exists():
        cl = read_json(d / "claims.json")
        with reading(d / "claims.json"):
            return [{"quote": str(c["quote"]), "verdict": str(c["verdict"]),
                     "evidence": str(c["evidence"])} for c in cl]
    text = read_text(d / "summary.md")
    out = []
    for ln in text.splitlines():
        parts = [p.strip() for p in ln.strip().strip("|").split(" | ")]
        if len(parts) == 3 and parts[1].startswith("**") and parts[1].endswith("**"):
            out.append({"quote": parts[0], "verdict": parts[1].strip("*"), "evidence": parts[2]})
    if not out:
        raise _bad(d / "summary.md", "no claims table")
    return out


def claims_block(d: Path, tid: str) -> str:
    """The claims with their verdict marked and the numbers behind each, then the findings
    of summary.md."""
    cl = read_claims(d)
    rows = [[md_inline(c["quote"]), verdict_badge(c["verdict"]), md_inline(c["evidence"])]
            for c in cl]
    notes = md_paragraphs(read_text(d / "summary.md")) if (d / "summary.md").exists() else ""
    return (table(tid, ["claim (Section 4)", "verdict", "measured"], rows, raw=True,
                  caption="summary.md: each claim judged from the runs of this directory",
                  cls="prose")
            + (details("notes and findings (summary.md)", notes, open_=True) if notes else ""))


def svg_files_block(fig_dir: Path, prefix: str, rel: str = "figures") -> str:
    """Every ``*.svg`` of ``fig_dir`` (written by mjftc), in figure-number order; ``rel``: the
    directory's name in the captions."""
    import re

    def order(p: Path):
        m = re.match(r"fig(\d+)", p.name)
        return (int(m[1]) if m else 999, p.name)

    out = []
    for i, p in enumerate(sorted(fig_dir.glob("*.svg"), key=order)):
        text = read_text(p)
        with reading(p):
            s = inline_svg(text, f"{prefix}{i}-", p.stem)
        out.append(figure_html(s, f"{rel}/{p.name}"))
    return "".join(out)


def stats_rows(metrics: dict) -> list[list]:
    """One row per metric of a campaign summary: n, mean, 95 % CI, std, percentiles."""
    rows = []
    for name, s in metrics.items():
        ci = s.get("ci95") or [None, None]
        rows.append([name, s.get("n"), s.get("mean"), ci[0], ci[1], s.get("std"), s.get("p5"),
                     s.get("p50"), s.get("p95")])
    return rows


STATS_COLS = ["metric", "n", "mean", "95 % CI low", "95 % CI high", "std", "p5", "median",
              "p95"]

