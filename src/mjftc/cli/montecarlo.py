"""``mjftc montecarlo``: chunked, resumable Monte Carlo campaigns (local processes or Dask):
the campaign (:mod:`mjftc.campaign.runner`), then its figures
(:mod:`mjftc.report.campaign_figures`)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from ..errors import StorageError, UsageError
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

__all__ = ["register"]

#: the command's options that are run_campaign's parameters of the same name
_LIBRARY_PARAMS = ("runs", "out", "seed", "chunk", "workers", "scheduler", "resume",
                   "force_workers")


def _progress_bar(label: str = "montecarlo"):
    """A rich progress bar (runs/s, ETA) on a TTY; None (quiet) otherwise."""
    if not sys.stderr.isatty():
        return None, None
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    class _Rate(TextColumn):
        def render(self, task):
            from rich.text import Text

            sp = task.finished_speed or task.speed
            return Text(f"{sp:,.0f} runs/s" if sp else "- runs/s")

    prog = Progress(TextColumn(label), BarColumn(), MofNCompleteColumn(), _Rate(""),
                    TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(),
                    console=Console(stderr=True), transient=False)
    state = {}

    def cb(done, total):
        if "task" not in state:
            state["task"] = prog.add_task("runs", total=total, completed=done)
        else:
            prog.update(state["task"], completed=done)

    return prog, cb


def register(app: typer.Typer) -> None:
    """Add ``montecarlo`` to the main app."""

    @app.command()
    @guarded
    def montecarlo(
        scenario: Scenario_,
        runs: Annotated[int, typer.Option("--runs", help="number of runs N")],
        out: Annotated[Path, typer.Option("--out", help="campaign directory")],
        seed: Seed_ = None,
        chunk: Chunk_ = 256,
        workers: Workers_ = 1,
        scheduler: Scheduler_ = None,
        resume: Annotated[bool, typer.Option("--resume", help="complete missing chunks of an "
                                             "existing campaign in --out")] = False,
        force_workers: ForceWorkers_ = False,
    ):
        """Monte Carlo campaign: DIR/campaign.zarr, DIR/summary.json, DIR/figures/."""
        from ..campaign import storage
        from ..report.campaign_figures import run_campaign_with_figures

        prog, bar = _progress_bar()
        started = []

        def cb(done, total):
            # first call: arguments and store are valid, the chunks are about to run
            if not started:
                started.append(True)
                if scheduler is None and done < total:
                    from ..api import prepare

                    compile_notice(prepare(scenario, seed=seed)[1])
                if prog is not None:
                    # started here, not before the campaign: its refresh thread would
                    # keep the figure process from being forked (report/painter.py)
                    prog.start()
            if bar is not None:
                bar(done, total)

        try:
            with flag_terms(*_LIBRARY_PARAMS, errors=(UsageError, StorageError)):
                s = run_campaign_with_figures(scenario, out, runs=runs, seed=seed, chunk=chunk,
                                              workers=workers, scheduler=scheduler,
                                              resume=resume, progress=cb,
                                              force_workers=force_workers,
                                              notify=lambda m: typer.echo(f"note: {m}",
                                                                          err=True))
        except KeyboardInterrupt:
            if prog is not None:
                prog.stop()
            try:
                led = storage.open_ledger(out)
                typer.echo(f"interrupted: {len(led.completed)} of {led.layout.n_chunks} chunks "
                           f"committed in {out}; complete it with --resume", err=True)
            except Exception:  # noqa: BLE001 - nothing was created yet
                typer.echo("interrupted", err=True)
            raise typer.Exit(130) from None
        finally:
            if prog is not None:
                prog.stop()
        ie = s["ise_e"]
        ci = ie["ci95"]
        ci_s = f" [{ci[0]:.4g}, {ci[1]:.4g}]" if ci else ""
        mean_s = f"{ie['mean']:.4g}" if ie["mean"] is not None else "n/a"
        typer.echo(f"wrote {out}: {s['runs_completed']} runs, {s['diverged']['count']} diverged; "
                   f"E int ||e||^2 dt = {mean_s}{ci_s} (95 % CI)")
