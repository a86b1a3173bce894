"""``mjftc design`` (Theorem 1 gains) and ``mjftc verify`` (independent certificate).

Exit codes. design: 0 gains written, 1 infeasible (nothing written), 2 bad input.
verify: 0 certified, 1 not certified, 2 bad input. Bad input is one line on stderr.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from ..errors import DesignInfeasible, UsageError
from .common import flag_terms, guarded

__all__ = ["register", "design_command", "verify_command"]


def _load(scenario: str):
    """The scenario, its system and its PartialGenerator (None unless some rate is "?")."""
    from ..scenario.assemble import build_system_partial
    from ..scenario.schema import resolve_scenario

    sc = resolve_scenario(scenario)
    return (sc, *build_system_partial(sc))


def design_command(
    scenario: Annotated[str, typer.Argument(help="TOML path or packaged scenario name")],
    out: Annotated[Path, typer.Option("--out", "-o", help="gains JSON file to write")],
    solver: Annotated[str, typer.Option(help="clarabel | scs | cvxopt | mosek")] = "clarabel",
    margin: Annotated[float | None, typer.Option(
        help="margin of the strict LMIs (default: observer.lmi_margin)")] = None,
    decay: Annotated[float | None, typer.Option(
        help="decay rate alpha, 1/s (default: observer.lmi_decay)")] = None,
    max_decay: Annotated[bool, typer.Option("--max-decay",
                                            help="bisect for the largest alpha")] = False,
):
    """Design observer gains from Theorem 1 (eq. (42)), or the variant observer.design names
    (lmi-mode-independent), and write them with their certificate."""
    from ..design.solvers import solver_name
    from ..report.gains_file import save_gains
    from ..scenario.design_cache import design_for

    with flag_terms("solver"):
        solver_name(solver)
    if margin is not None and not (np.isfinite(margin) and margin >= 0):
        raise UsageError(f"--margin {margin!r}: must be a finite number >= 0")
    if decay is not None and not (np.isfinite(decay) and decay >= 0):
        raise UsageError(f"--decay {decay!r}: must be a finite number >= 0 (1/s)")
    if decay is not None and max_decay:
        raise UsageError("--decay and --max-decay exclude each other; give one")
    if out.exists() and out.is_dir():
        raise UsageError(f"--out {str(out)!r} is a directory; give a file name")
    sc, system, rates = _load(scenario)
    ob = sc.observer
    with flag_terms("solver", "margin", "decay", errors=(UsageError, DesignInfeasible)):
        g = design_for(sc, system, rates, solver=solver,
                       margin=ob.lmi_margin if margin is None else margin,
                       decay=ob.lmi_decay if decay is None else decay, max_decay=max_decay)
    save_gains(g, out)
    d = g.design
    typer.echo(f"wrote {out}: solver {d['solver']} ({d['status']}), "
               f"solve {d['solve_time_s']:.3f} s,"
               f" alpha {d['alpha']:.4g} 1/s, mean-square abscissa {d['ms_abscissa']:.4g} 1/s")


def verify_command(
    scenario: Annotated[str, typer.Argument(help="TOML path or packaged scenario name")],
    gains: Annotated[Path, typer.Option("--gains", "-g", help="gains JSON file")],
    as_json: Annotated[bool, typer.Option("--json", help="print the certificate as JSON")] = False,
    plot: Annotated[Path | None, typer.Option(
        help="directory for a PNG of the exact E||eps(t)||^2")] = None,
    detector_delay: Annotated[float | None, typer.Option(
        help="certify under a detector of this mean delay tau_d (s): the computer knows only "
             "the detected mode (default: observer.detector_delay when observer.design = "
             "lmi-asynchronous)")] = None,
    false_alarm: Annotated[float | None, typer.Option(
        help="the detector's false-alarm rate to each wrong mode (1/s; default "
             "observer.detector_false_alarm)")] = None,
):
    """Certify gains independently: eigenvalues, exact mean-square stability, LMI residuals;
    with a detector model, exactly under the joint chain (true mode, detected mode)."""
    from ..design.certify import certify
    from ..scenario.gains_file import load_gains

    if plot is not None and plot.exists() and not plot.is_dir():
        raise UsageError(f"--plot {str(plot)!r} is a file; give a directory")
    for name, v, ok in (("--detector-delay", detector_delay, lambda x: x > 0),
                        ("--false-alarm", false_alarm, lambda x: x >= 0)):
        if v is not None and not (np.isfinite(v) and ok(v)):
            raise UsageError(f"{name} {v!r}: must be a finite number "
                             + ("> 0 (s)" if name == "--detector-delay" else ">= 0 (1/s)"))
    sc, system, rates = _load(scenario)
    g = load_gains(gains, system)
    _check_kind(sc, g, gains)
    if detector_delay is not None or false_alarm is not None \
            or sc.observer.design == "lmi-asynchronous":
        from ..design.asynchronous import certify_asynchronous
        from ..errors import ScenarioError
        from ..scenario.design_cache import detector_of

        if rates is not None:
            raise ScenarioError("markov.generator has '?' rates: the detector's joint chain "
                                "needs every rate; give numbers to verify under a detector")
        acert = certify_asynchronous(system, g, detector_of(sc, detector_delay, false_alarm))
        typer.echo(acert.dumps() if as_json else acert.table())
        if not acert.certified:
            raise typer.Exit(1)
        return
    cert = certify(system, g, Ts=1.0 / sc.simulation.control_rate, rates=rates)
    if plot is not None:
        from ..report.figures import plot_second_moment

        p = plot_second_moment(sc, system, g, plot)
        if not as_json:
            typer.echo(f"wrote {p}")
    if as_json:
        typer.echo(json.dumps(cert.to_json(), indent=1))
    else:
        typer.echo(cert.table())
    if not cert.certified:
        raise typer.Exit(1)


def _check_kind(sc, g, path) -> None:
    """Gains of another LMI design kind than the scenario's observer.design: one line."""
    from ..errors import GainsError
    from ..scenario.design_cache import LMI_DESIGNS

    want = sc.observer.design
    got = g.design.get("method") if isinstance(g.design, dict) else None
    if want in LMI_DESIGNS and want != "lmi" and got in LMI_DESIGNS and got != want:
        raise GainsError(f"{path}: design.method = {got!r}, but the scenario's observer.design "
                         f"= {want!r}: gains of another design kind; design them for this "
                         "scenario with 'mjftc design', or set observer.design to the gains' "
                         "kind (or 'file')")


def register(app: typer.Typer) -> None:
    """Add ``design`` and ``verify`` to the main app."""
    app.command("design")(guarded(design_command))
    app.command("verify")(guarded(verify_command))
