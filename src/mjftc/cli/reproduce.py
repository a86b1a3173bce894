"""``mjftc reproduce``: the paper's Section 4 (:mod:`mjftc.report.reproduce`)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from .common import check_out, compile_notice, guarded

__all__ = ["register"]


def reproduce(
    out: Annotated[Path, typer.Option("--out", help="output directory")] = Path("results"),
    seed: Annotated[int | None, typer.Option(help="overrides the paper scenario's seed")] = None,
    rotorpy: Annotated[bool | None, typer.Option(
        "--rotorpy/--no-rotorpy", help="add our rotor plant against RotorPy (DIR/rotorpy; "
        "default: when the [rotorpy] extra is installed)")] = None,
    beyond: Annotated[bool, typer.Option(
        "--beyond/--no-beyond", help="add issue 13's study (DIR/beyond: observer designs and "
        "controllers under mode information known/delayed/unknown, Monte Carlo per cell) and "
        "the Monte Carlo campaign of the stochastic-stability claim")] = True,
    beyond_runs: Annotated[int | None, typer.Option(
        help="runs per cell of the --beyond study (default 100; at least 2)")] = None,
):
    """Reproduce the paper's Section 4: the run, its figures and the comparisons."""
    from ..api import prepare
    from ..report.reproduce import reproduce as run

    check_out(out)
    if beyond_runs is not None and beyond_runs < 2:
        from ..errors import UsageError

        raise UsageError(f"--beyond-runs {beyond_runs}: give at least 2 runs per cell (a CI "
                         "needs two), e.g. --beyond-runs 100")
    if rotorpy:
        from ..errors import UsageError
        from ..integrations.rotorpy import MISSING
        from ..integrations.rotorpy_compare import available

        if not available():
            raise UsageError(f"--rotorpy: {MISSING}")
    compile_notice(prepare("paper", seed=seed)[1], runs=1)  # its runs are single runs
    start = _beyond_notice() if beyond else None
    for line in run(out, seed=seed, rotorpy=rotorpy, beyond=beyond,
                    beyond_runs=beyond_runs, on_study=start):
        typer.echo(line)


def _beyond_notice():
    """One line on stderr when the study's campaigns must compile kernel structures first;
    returns what starts those compiles (in the background, side by side), which reproduce
    calls when its second phase starts: started at once, they took the core the paper's
    reference-loop runs need (first publish 31 s instead of 16-20 s from an empty cache,
    measured), while the paper's own kernel, the study's too, compiles from the start."""
    from ..analysis.beyond import PLANTS, ROWS
    from ..api import prepare
    from ..sim.engine import kernel_cached, structure
    from ..sim.kernel.background import background_enabled, compile_in_background

    todo = {}
    for plant in PLANTS:
        for law in dict.fromkeys(law for _, law in ROWS):
            pb = prepare(plant, controller=law)[1]
            if pb.reference_only is None and not kernel_cached(pb):
                todo.setdefault(structure(pb, specialize=False)[0].key, pb)
    side = background_enabled()

    def start() -> None:
        for pb in todo.values() if side else ():
            if not kernel_cached(pb):
                # side by side; a campaign that needs one waits for its compile
                # (sim/engine.py) instead of starting another
                compile_in_background(pb, structure(pb, specialize=False)[0])

    if todo:
        typer.echo(f"note: --beyond runs Monte Carlo campaigns on the compiled kernel: "
                   f"{len(todo)} structure(s) compile first (about a minute each, once per "
                   f"machine{', side by side in the background' if side else ''}); "
                   "--no-beyond skips the study", err=True)
    return start


def register(app: typer.Typer) -> None:
    """Add ``reproduce`` to the main app."""
    app.command()(guarded(reproduce))
