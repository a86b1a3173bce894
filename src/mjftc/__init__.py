"""mjftc: observer-based fault-tolerant control of Markov jump nonlinear systems.

Implements and extends Drones 2022, 6(9), 233 (FAFE adaptive observer, NFTSM controller,
LMI design, Monte Carlo). Quick start::

    import mjftc
    sc = mjftc.load_scenario("paper")
    res = mjftc.simulate(sc, seed=1)
    df = res.to_pandas()
    res.plot("figures")
"""

from .api import load_scenario, simulate
from .errors import (
                     DesignInfeasible,
                     GainsError,
                     MjftcError,
                     ScenarioError,
                     SimulationDiverged,
                     UsageError,
)

__version__ = "0.1.0"
__all__ = ["load_scenario", "simulate", "MjftcError", "ScenarioError", "GainsError",
           "UsageError", "DesignInfeasible", "SimulationDiverged", "__version__"]
