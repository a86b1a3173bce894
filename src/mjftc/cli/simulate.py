"""``mjftc simulate``: one run into a directory (trajectory.csv, metrics.json, figures/,
scenario.toml, gains.json)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ..control import CONTROLLERS
from ..errors import SimulationDiverged
from ..estimation.fafe import OBSERVERS
from .common import Scenario_, check_out, compile_notice, fail, guarded

__all__ = ["register"]


def simulate(
    scenario: Scenario_,
    out: Annotated[Path, typer.Option("--out", help="output directory")],
    seed: Annotated[int | None, typer.Option(help="overrides simulation.seed")] = None,
    horizon: Annotated[float | None, typer.Option(help="overrides simulation.horizon [s]")] = None,
    observer: Annotated[str | None, typer.Option(
        help=" | ".join(OBSERVERS.names()))] = None,
    controller: Annotated[str | None, typer.Option(
        help=" | ".join(CONTROLLERS.names()))] = None,
    force: Annotated[bool, typer.Option(
        "--force", help="write into a non-empty --out, replacing its files")] = False,
):
    """Simulate one run; write trajectory.csv, metrics.json, figures/, scenario.toml."""
    from ..api import prepare
    from ..report.run_files import write_run
    from ..sim.engine import simulate_problem

    check_out(out, force)
    sc, pb = prepare(scenario, seed=seed, horizon=horizon, observer=_law(observer, "observer"),
                     controller=_law(controller, "controller"))
    res = simulate_problem(pb, seed=sc.simulation.seed, engine=compile_notice(pb, runs=1))
    m = write_run(res, out)
    if res.diverged[0]:
        fail(SimulationDiverged(res.divergence_message(0) + f"; partial results in {out}"))
    _summary(m, out, res.problem.system)


def _law(v, kind):
    """``--observer`` / ``--controller``: a law of the registry."""
    if v is None:
        return None
    from ..errors import UsageError
    from ..scenario.schema import SECTIONS

    valid = SECTIONS[kind].names()
    if v not in valid:
        raise UsageError(f"--{kind} {v!r}: unknown; valid: {', '.join(valid)}")
    return v


def _summary(m: dict, out: Path, system):
    from ..report.labels import common_unit

    st = ", ".join(f"{k} {v['settling_time']:.3g} s" if v["settling_time"] is not None
                   else f"{k} never" for k, v in m["states"].items())
    fe = m["fault_estimation_error"]
    gu = common_unit(system.fault_units)
    typer.echo(f"wrote {out}: settling ({m['settle_band']:g} band): {st}; "
               f"RMS |g - ghat| last 70%: {fe['rms_last70']:.3g}"
               f"{'' if gu == '-' else ' ' + gu}; "
               f"mode switches: {m['modes']['switches']}")


def register(app: typer.Typer) -> None:
    """Add ``simulate`` to the main app."""
    app.command()(guarded(simulate))
