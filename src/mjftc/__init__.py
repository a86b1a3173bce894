"""mjftc: observer-based fault-tolerant control of Markov jump nonlinear systems.

Implements and extends Drones 2022, 6(9), 233 (FAFE adaptive observer, NFTSM controller,
LMI design, Monte Carlo). Quick start::

    import mjftc
    sc = mjftc.load_scenario("paper")
    res = mjftc.simulate(sc, seed=1)
    df = res.to_pandas()
    res.plot("figures")
"""

import os as _os
import sys as _sys

if "numpy" not in _sys.modules:
    # One BLAS thread. mjftc's matrices are tiny (expm of 9 x 9, Kronecker operators of a few
    # hundred), so BLAS threads only cost: after any call, OpenBLAS's idle thread spins on a
    # core for a long time and takes it from the simulation kernel's threads (measured with
    # perf: 42 % of all CPU samples in blas_thread_server during single runs, and the batch
    # kernel's median 1.39 s -> 1.20 s for 2048 runs when it is off). Honoured only if numpy
    # is not imported yet; an explicit setting by the user wins.
    _os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from .api import load_scenario, simulate  # noqa: E402
from .errors import (  # noqa: E402
    DesignInfeasible,
    GainsError,
    MjftcError,
    ScenarioError,
    SimulationDiverged,
    UsageError,
)
from .flight import FlightComputer  # noqa: E402
from .integrations.control import scenario_from_control  # noqa: E402  (python-control: lazily)

__version__ = "0.1.0"
__all__ = ["load_scenario", "simulate", "FlightComputer", "scenario_from_control", "MjftcError",
           "ScenarioError", "GainsError", "UsageError", "DesignInfeasible", "SimulationDiverged",
           "__version__"]
