"""The Python entry points: ``load_scenario`` and ``simulate``."""

from __future__ import annotations

from .config import Scenario, resolve_scenario
from .errors import UsageError
from .setup import Problem, build_problem
from .sim.engine import simulate_problem
from .sim.result import SimResult

__all__ = ["load_scenario", "simulate", "prepare"]


def load_scenario(name_or_path) -> Scenario:
    """Load a TOML scenario (path) or a packaged one (name), fully validated.

    Raises :class:`~mjftc.errors.ScenarioError` with a one-line message on bad input.
    """
    sc = resolve_scenario(name_or_path)
    build_problem(sc)  # second-stage validation (generator, matrices, expressions, gains)
    return sc


def prepare(scenario: Scenario | str, *, seed: int | None = None,
            horizon: float | None = None, observer: str | None = None,
            controller: str | None = None) -> tuple[Scenario, Problem]:
    """Apply overrides to a copy of the scenario and build its problem."""
    sc = resolve_scenario(scenario) if isinstance(scenario, str) else scenario
    base = sc.base_dir
    sc = sc.model_copy(deep=True)
    sc.base_dir = base
    from pydantic import ValidationError

    from .config import _one_line

    try:
        if seed is not None:
            sc.simulation.seed = seed
        if horizon is not None:
            sc.simulation.horizon = horizon
        if observer is not None:
            sc.observer.law = observer
        if controller is not None:
            sc.controller.law = controller
    except ValidationError as exc:
        raise _one_line(exc, "option") from None
    return sc, build_problem(sc)


def simulate(scenario: Scenario | str, *, seed: int | None = None, horizon: float | None = None,
             runs: int = 1, record_every: int = 1, throw: bool = False,
             observer: str | None = None, controller: str | None = None) -> SimResult:
    """Simulate a scenario: ``runs`` independent runs (a single run is the batch of one).

    Parameters
    ----------
    scenario : Scenario or str
        A loaded scenario, a TOML path or a packaged name.
    seed : int, optional
        Overrides ``simulation.seed``; run i draws from ``SeedSequence(seed, spawn_key=(i,))``.
    horizon : float, optional
        Overrides ``simulation.horizon`` (s).
    throw : bool
        Raise :class:`~mjftc.errors.SimulationDiverged` if a run diverged (the result is
        attached to the exception); otherwise the result flags it in ``diverged``.
    """
    if runs <= 0:
        raise UsageError(f"runs = {runs}: must be >= 1")
    if record_every <= 0:
        raise UsageError(f"record_every = {record_every}: must be >= 1")
    sc, pb = prepare(scenario, seed=seed, horizon=horizon, observer=observer,
                     controller=controller)
    res = simulate_problem(pb, seed=sc.simulation.seed, runs=runs, record_every=record_every)
    if throw:
        res.raise_if_diverged()
    return res
