"""mjftc: observer-based fault-tolerant control of Markov jump nonlinear systems.

Implements and extends Drones 2022, 6(9), 233 (FAFE adaptive observer, NFTSM controller,
LMI design, Monte Carlo). Quick start::

    import mjftc
    sc = mjftc.load_scenario("paper")
    res = mjftc.simulate(sc, seed=1)
    df = res.to_pandas()
    res.plot("figures")

Importing mjftc changes nothing global. ``load_scenario`` and ``simulate`` (and the
subpackages) are imported on first use, so that ``import mjftc.cli`` can set the BLAS thread
count before anything imports numpy (see :mod:`mjftc.cli` and docs/DECISIONS.md).
"""

import importlib as _importlib

from .errors import (
    DesignInfeasible,
    GainsError,
    MjftcError,
    ScenarioError,
    SimulationDiverged,
    UsageError,
)

__version__ = "0.1.0"
__all__ = ["load_scenario", "simulate", "FlightComputer", "scenario_from_control", "MjftcError",
           "ScenarioError", "GainsError", "UsageError", "DesignInfeasible", "SimulationDiverged",
           "__version__"]

#: the public names imported on first use, and their modules
_API = {"load_scenario": ".api", "simulate": ".api", "FlightComputer": ".flight",
        "scenario_from_control": ".integrations.control"}


def __getattr__(name: str):
    """``mjftc.simulate``, ``mjftc.FlightComputer``, ... from their modules, and a subpackage
    (``mjftc.sim``) imported when first named, as an eager import of them made them."""
    if name in _API:
        value = getattr(_importlib.import_module(_API[name], __name__), name)
        globals()[name] = value
        return value
    if not name.startswith("_"):
        try:
            return _importlib.import_module(f".{name}", __name__)
        except ModuleNotFoundError as exc:
            if exc.name != f"{__name__}.{name}":
                raise
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_API))
