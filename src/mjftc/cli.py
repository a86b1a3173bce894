"""Command line: parse, call the library, print, exit codes.

Exit codes: 0 success; 1 the method could not deliver (design infeasible, not certified,
simulation diverged); 2 bad input (one line on stderr naming the field, the value and the
fix; nothing written).
"""

from __future__ import annotations

import functools
import os
import sys
from pathlib import Path
from typing import Annotated

import typer

from .errors import MjftcError, SimulationDiverged

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="Observer-based fault-tolerant control of Markov jump nonlinear systems.")


def fail(exc: MjftcError):
    typer.echo(f"error: {exc}", err=True)
    raise typer.Exit(exc.exit_code)


def guarded(fn):
    """Turn mjftc errors into one line on stderr and their exit code; no traceback."""

    @functools.wraps(fn)
    def wrapper(*a, **kw):
        try:
            return fn(*a, **kw)
        except MjftcError as exc:
            fail(exc)
        except KeyboardInterrupt:
            typer.echo("interrupted", err=True)
            raise typer.Exit(130) from None

    return wrapper


Scenario_ = Annotated[str, typer.Argument(help="TOML path or packaged scenario name")]


@app.command()
@guarded
def scenarios():
    """List the packaged scenarios."""
    from .scenario.schema import packaged_scenarios

    for name, desc in packaged_scenarios().items():
        typer.echo(f"{name:20s} {desc}")


@app.command()
@guarded
def show(name: Scenario_):
    """Print a scenario as TOML with every default written out."""
    from .api import load_scenario
    from .scenario.schema import dump_scenario

    typer.echo(dump_scenario(load_scenario(name)), nl=False)


def compile_notice(problem):
    """One line on stderr when the kernel of ``problem`` must be compiled first (once per
    structure of the system and machine, see mjftc.sim.codegen)."""
    from .sim.engine import kernel_cached

    if not kernel_cached(problem):
        typer.echo("note: compiling the simulation kernel for this system's structure (once, "
                   "about a minute; cached afterwards)", err=True)


def _check_out(out: Path):
    from .errors import UsageError

    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a directory; choose another path")


@app.command()
@guarded
def simulate(
    scenario: Scenario_,
    out: Annotated[Path, typer.Option("--out", help="output directory")],
    seed: Annotated[int | None, typer.Option(help="overrides simulation.seed")] = None,
    horizon: Annotated[float | None, typer.Option(help="overrides simulation.horizon [s]")] = None,
    observer: Annotated[str | None, typer.Option(help="fafe | conventional")] = None,
    controller: Annotated[str | None, typer.Option(help="nftsm | ntsm | smc | pd")] = None,
):
    """Simulate one run; write trajectory.csv, metrics.json, figures/, scenario.toml."""
    from .api import prepare
    from .report import write_run
    from .sim.engine import simulate_problem

    _check_out(out)
    sc, pb = prepare(scenario, seed=seed, horizon=horizon, observer=_law(observer, "observer"),
                     controller=_law(controller, "controller"))
    compile_notice(pb)
    res = simulate_problem(pb, seed=sc.simulation.seed)
    m = write_run(res, out)
    if res.diverged[0]:
        fail(SimulationDiverged(res.divergence_message(0) + f"; partial results in {out}"))
    _summary(m, out)


def _law(v, kind):
    if v is None:
        return None
    from .errors import UsageError

    valid = {"observer": ("fafe", "conventional"), "controller": ("nftsm", "ntsm", "smc", "pd")}
    if v not in valid[kind]:
        raise UsageError(f"--{kind} {v!r}: unknown; valid: {', '.join(valid[kind])}")
    return v


def _summary(m: dict, out: Path):
    st = ", ".join(f"{k} {v['settling_time']:.3g} s" if v["settling_time"] is not None
                   else f"{k} never" for k, v in m["states"].items())
    fe = m["fault_estimation_error"]
    typer.echo(f"wrote {out}: settling ({m['settle_band']:g} band): {st}; "
               f"RMS |g - ghat| last 70%: {fe['rms_last70']:.3g}; "
               f"mode switches: {m['modes']['switches']}")


@app.command()
@guarded
def reproduce(
    out: Annotated[Path, typer.Option("--out", help="output directory")] = Path("results"),
    seed: Annotated[int | None, typer.Option(help="overrides the paper scenario's seed")] = None,
):
    """Reproduce the paper's Section 4: the run, its figures and the comparisons."""
    from .api import prepare
    from .reproduce import reproduce as run

    _check_out(out)
    compile_notice(prepare("paper", seed=seed)[1])
    for line in run(out, seed=seed):
        typer.echo(line)


def _register_optional():
    """Commands that live in their own modules (design/verify, compare, montecarlo)."""
    import importlib

    for mod in ("cli_design", "cli_compare", "cli_montecarlo"):
        try:
            m = importlib.import_module(f"mjftc.{mod}")
        except ModuleNotFoundError as exc:
            if exc.name != f"mjftc.{mod}":
                raise
            continue
        m.register(app)


_register_optional()


def main():
    """The console script. Ends with ``os._exit`` once the command has returned and the
    standard streams are flushed: every file of ours is closed and renamed into place by
    then, and the interpreter's own shutdown (finalising numba, llvmlite, matplotlib, zarr
    and their threads) took 0.4 s of a 10^4-run campaign's 9 s (measured)."""
    try:
        app(prog_name="mjftc")
        code = 0
    except SystemExit as exc:
        if exc.code is None or isinstance(exc.code, int):
            code = exc.code or 0
        else:  # a message: let Python print it as it would
            raise
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
