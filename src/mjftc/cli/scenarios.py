"""``mjftc scenarios`` (the packaged scenarios) and ``mjftc show`` (one, as TOML)."""

from __future__ import annotations

import typer

from .common import Scenario_, guarded

__all__ = ["register"]


def scenarios():
    """List the packaged scenarios."""
    from ..scenario.schema import packaged_scenarios

    for name, desc in packaged_scenarios().items():
        typer.echo(f"{name:20s} {desc}")


def show(name: Scenario_):
    """Print a scenario as TOML with every default written out."""
    from ..api import load_scenario
    from ..scenario.schema import dump_scenario

    typer.echo(dump_scenario(load_scenario(name)), nl=False)


def register(app: typer.Typer) -> None:
    """Add ``scenarios`` and ``show`` to the main app."""
    app.command()(guarded(scenarios))
    app.command()(guarded(show))
