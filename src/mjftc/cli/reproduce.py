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
):
    """Reproduce the paper's Section 4: the run, its figures and the comparisons."""
    from ..api import prepare
    from ..report.reproduce import reproduce as run

    check_out(out)
    if rotorpy:
        from ..errors import UsageError
        from ..integrations.rotorpy import MISSING
        from ..integrations.rotorpy_compare import available

        if not available():
            raise UsageError(f"--rotorpy: {MISSING}")
    compile_notice(prepare("paper", seed=seed)[1], runs=1)  # its runs are single runs
    for line in run(out, seed=seed, rotorpy=rotorpy):
        typer.echo(line)


def register(app: typer.Typer) -> None:
    """Add ``reproduce`` to the main app."""
    app.command()(guarded(reproduce))
