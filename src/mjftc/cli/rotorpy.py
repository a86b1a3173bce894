"""``mjftc rotorpy``: one run of a rotor scenario on RotorPy's vehicle (the optional extra
``[rotorpy]``): the files of ``mjftc simulate`` (trajectory.csv with the same columns,
metrics.json, figures/, scenario.toml, gains.json) and vehicle.json, the vehicle's
parameters used (mjftc.integrations.rotorpy)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from ..errors import ScenarioError, SimulationDiverged, UsageError
from .common import Scenario_, check_out, fail, flag_terms, guarded

__all__ = ["register"]


def rotorpy(
    scenario: Scenario_,
    out: Annotated[Path, typer.Option("--out", help="output directory")],
    vehicle: Annotated[str, typer.Option(
        help="ours (the scenario's [plant]) | px4-sih | hummingbird | crazyflie | "
             "crazyflie-brushless (RotorPy 3.0.0's parameter files)")] = "ours",
    seed: Annotated[int | None, typer.Option(help="overrides simulation.seed")] = None,
):
    """Fly the scenario's flight computer on RotorPy's multirotor under the scenario's Markov
    rotor faults; write simulate's files and vehicle.json."""
    from ..integrations.rotorpy import rotorpy_problem, rotorpy_run
    from ..io import atomic_write_text, staged_dir
    from ..report.run_files import write_run_files

    check_out(out)
    with flag_terms("vehicle", errors=(UsageError, ScenarioError)):
        sc, pb, veh = rotorpy_problem(scenario, vehicle, seed=seed)
    typer.echo(f"note: RotorPy's {vehicle} vehicle (solve_ivp each 1/control_rate; about "
               "1 s per simulated second)", err=True)
    res = rotorpy_run(pb, veh, seed=sc.simulation.seed)
    with staged_dir(Path(out)) as tmp:
        m = write_run_files(res, tmp)
        atomic_write_text(tmp / "vehicle.json", json.dumps(veh.to_json(), indent=1) + "\n")
    if res.diverged[0]:
        fail(SimulationDiverged(res.divergence_message(0) + f"; partial results in {out}"))
    a = m["states"]
    st = ", ".join(f"{k} {v['settling_time']:.3g} s" if v["settling_time"] is not None
                   else f"{k} never" for k, v in list(a.items())[:3])
    typer.echo(f"wrote {out}: RotorPy {vehicle}: settling ({m['settle_band']:g} band): {st}; "
               f"mode switches: {m['modes']['switches']}")


def register(app: typer.Typer) -> None:
    """Add ``rotorpy`` to the main app."""
    app.command()(guarded(rotorpy))
