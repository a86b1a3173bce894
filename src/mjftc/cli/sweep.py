"""``mjftc sweep``: a Monte Carlo campaign at every point of a parameter grid, on common
random numbers, one store (:mod:`mjftc.campaign.sweep`), then its figure
(:mod:`mjftc.report.sweep_figures`)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from .common import (
    Chunk_,
    ForceWorkers_,
    Scenario_,
    Scheduler_,
    Seed_,
    Workers_,
    compile_notice,
    flag_terms,
    guarded,
)
from .montecarlo import _progress_bar

__all__ = ["register"]

#: the command's options that are run_sweep's parameters of the same name
_LIBRARY_PARAMS = ("set", "runs", "out", "seed", "zip", "chunk", "workers", "scheduler",
                   "resume", "yes", "metric", "force_workers")


def register(app: typer.Typer) -> None:
    """Add ``sweep`` to the main app."""

    @app.command()
    @guarded
    def sweep(
        scenario: Scenario_,
        sets: Annotated[list[str], typer.Option(
            "--set", help="KEY=VALUES: a dotted scenario key (observer.zeta, "
            "plant.effectiveness[2][0], markov.rate_scale) and a list 0,0.5,1, a range a:b:n "
            "or log:a:b:n; repeat for a grid")],
        runs: Annotated[int, typer.Option("--runs", help="runs per point N")],
        out: Annotated[Path, typer.Option("--out", help="sweep directory")],
        seed: Seed_ = None,
        zip_: Annotated[bool, typer.Option("--zip", help="the i-th values of every --set "
                                           "together instead of the Cartesian product")] = False,
        chunk: Chunk_ = 256,
        workers: Workers_ = 1,
        scheduler: Scheduler_ = None,
        resume: Annotated[bool, typer.Option("--resume", help="complete the missing points "
                                             "and chunks of an existing sweep in --out")] = False,
        yes: Annotated[bool, typer.Option("--yes", help="run a sweep estimated above the "
                                          "time or store-size limit")] = False,
        metric: Annotated[list[str] | None, typer.Option(
            "--metric", help="metric drawn over the sweep (repeat; default ise_e and "
            "tracking_error.rms)")] = None,
        force_workers: ForceWorkers_ = False,
    ):
        """Parameter sweep: DIR/sweep.zarr, DIR/summary.json, DIR/points/, DIR/figures/."""
        from ..campaign import sweep_store
        from ..errors import StorageError, UsageError
        from ..report.sweep_figures import DEFAULT_METRICS, run_sweep_with_figures

        prog, bar = _progress_bar("sweep")
        plans = []

        def on_plan(plan):  # before anything is written: the size and time estimate
            plans.append(plan)
            typer.echo(plan.describe(), err=True)

        def cb(done, total):
            if not plans[1:]:  # first call: the chunks are about to run
                plans.append(None)
                if scheduler is None and done < total:
                    compile_notice(plans[0].ok[0].problem)
            if bar is not None:
                bar(done, total)

        try:
            if prog is not None:
                prog.start()
            with flag_terms(*_LIBRARY_PARAMS, errors=(UsageError, StorageError)):
                s = run_sweep_with_figures(
                    scenario, out, sets=list(sets), runs=runs, seed=seed, zip_=zip_,
                    chunk=chunk, workers=workers, scheduler=scheduler, resume=resume, yes=yes,
                    metrics=tuple(metric) if metric else DEFAULT_METRICS,
                    on_plan=on_plan, progress=cb, force_workers=force_workers,
                    notify=lambda m: typer.echo(f"note: {m}", err=True))
        except KeyboardInterrupt:
            if prog is not None:
                prog.stop()
            try:
                led = sweep_store.open_sweep_ledger(out)
                typer.echo(f"interrupted: {len(led.completed)} chunks of "
                           f"{led.n_points} points committed in {out}; complete it with "
                           "--resume", err=True)
            except Exception:  # noqa: BLE001 - nothing was created yet
                typer.echo("interrupted", err=True)
            raise typer.Exit(130) from None
        finally:
            if prog is not None:
                prog.stop()
        failed = [p for p in s["points"] if p["status"] == "failed"]
        div = [p for p in s["points"] if p["status"] == "diverged"]
        typer.echo(f"wrote {out}: {s['n_points']} points x {s['runs']} runs, "
                   f"{len(failed)} failed, {len(div)} with diverged runs")
        for p in failed + div:
            vals = ", ".join(f"{k}={v:g}" for k, v in p["values"].items())
            typer.echo(f"  {p['status']} at {vals}: {p.get('reason')}", err=True)
