"""``mjftc robustness SCENARIO --runs N --out DIR [--seed S]``: the paper's idealised loop on
the rotor vehicle, one idealisation removed at a time, then all at once, for FAFE, the
conventional law and the ESO (:mod:`mjftc.analysis.robustness`); writes robustness.csv,
robustness.md and robustness.png."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from .common import Scenario_, check_out, guarded

__all__ = ["register"]


def robustness(
    scenario: Scenario_,
    runs: Annotated[int, typer.Option("--runs", help="runs N per row and observer")],
    out: Annotated[Path, typer.Option("--out", help="output directory")],
    seed: Annotated[int | None, typer.Option(help="overrides simulation.seed")] = None,
):
    """Robustness study: robustness.csv, robustness.md, robustness.png."""
    from ..analysis.robustness import ROWS, late_start, run_study, study_scenario
    from ..api import prepare
    from ..errors import UsageError
    from ..report.robustness import write_robustness

    if runs < 1:
        raise UsageError(f"--runs {runs}: give at least 1 run per row and observer")
    check_out(out)
    sc, _ = prepare(scenario, seed=seed)
    study_scenario(sc, ROWS[-1][1], "fafe")  # a scenario the study cannot use fails here
    s = sc.simulation.seed

    def progress(r):
        typer.echo(f"{r['row']:>24} {r['observer']:>12}: diverged {100 * r['diverged']:.0f} %, "
                   f"max |angle| after 3 s mean {r['max_angle_after_3s_mean']:.4g} rad",
                   err=True)

    rows = run_study(sc, runs, s, progress=progress)
    write_robustness(rows, out, {"scenario": sc.name, "runs": runs, "seed": s,
                                 "horizon": sc.simulation.horizon,
                                 "controller": sc.controller.law,
                                 "after": late_start(sc.simulation.horizon)})
    typer.echo(f"wrote {out}/robustness.csv, robustness.md, robustness.png")


def register(app: typer.Typer) -> None:
    """Add ``robustness`` to the main app."""
    app.command()(guarded(robustness))
