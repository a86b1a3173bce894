"""The flight computer: observer + controller, the object a user embeds in their own loop.

One cycle at the sample t_k, as the compiled kernel runs it (:mod:`mjftc.sim.kernel`):

1. the observer's estimates at t_k from the measurement y_k and the mode the computer
   believes (``observer.correct``: e_y = y_k - C_i xhat_k, ghat_k = eta_k + zeta Lambda T_i e_y,
   eq. (28) integrated);
2. the input u_k from (xhat_k, ghat_k) by the controller law (eqs. (34)-(35)), held over
   [t_k, t_k + Ts] (zero-order hold);
3. the observer's prediction to t_{k+1} with u_k + f_k held (``observer.predict``), f_k the
   known input-channel signal averaged over the interval (Simpson, its left limit at the
   end of the interval).

The flight computer knows only what it is told at t_k: y_k and the mode. ::

    fc = mjftc.FlightComputer("paper")
    fc.reset()
    for k in range(K):
        u = fc.step(k * fc.Ts, y, mode)      # mode 1..N, as in files
        ... integrate the plant over [t_k, t_k + Ts] with u held ...
"""

from __future__ import annotations

import numpy as np

from .errors import UsageError
from .estimation.fafe import OBSERVERS

__all__ = ["FlightComputer"]


class FlightComputer:
    """Observer + controller of a scenario, one sample at a time (numpy).

    Parameters
    ----------
    scenario : Scenario or str
        A loaded scenario, a TOML path or a packaged name.
    gains : ObserverGains, optional
        Overrides the scenario's observer design (as :func:`mjftc.simulate` gets them).
    params : array, optional
        Values of the scenario's ``[parameters]`` used by the signals (default: nominal).

    Attributes
    ----------
    observer : FAFEObserver
        ``correct(y, mode0)`` -> (xhat, ghat); ``predict(u + f)``; ``reset(xhat0, ghat0)``.
    controller : ControllerLaw
        ``step(xhat, ghat, mode0, f)`` -> u.
    Ts : float
        Control period (s).
    xhat, ghat : arrays
        The estimates the last ``u`` was computed from.
    """

    def __init__(self, scenario, gains=None, params=None):
        from .api import prepare
        from .scenario.assemble import build_problem

        sc, pb = prepare(scenario)
        if gains is not None:
            pb = build_problem(sc, gains)
        self._setup(pb, params)

    @classmethod
    def from_problem(cls, problem, params=None, f_at=None) -> FlightComputer:
        """The flight computer of an assembled :class:`~mjftc.scenario.assemble.Problem`.
        ``f_at(t, left)``: f(t) (its left limit with ``left``) where the caller has the
        values already (the reference loop's table); default: the scenario's signals."""
        fc = cls.__new__(cls)
        fc._setup(problem, params)
        if f_at is not None:
            fc._f_at = f_at
        return fc

    def _setup(self, pb, params) -> None:
        sc = pb.scenario
        self.scenario, self.problem = sc, pb
        self.system = pb.system
        self.Ts = pb.Ts
        self.observer = OBSERVERS.get(sc.observer.law)(pb.system, pb.gains, pb.Ts)
        self.controller = pb.controller.fresh(pb.Ts)
        self.params = (pb.param_values.copy() if params is None
                       else np.asarray(params, float).copy())
        self.reset()

    @property
    def n_modes(self) -> int:
        return self.system.n_modes

    def reset(self, xhat0=None, ghat0=None) -> None:
        """Initial estimates (default: the scenario's ``initial.xhat``, ``initial.ghat``)."""
        pb = self.problem
        self.observer.reset(pb.xhat0 if xhat0 is None else xhat0,
                            pb.ghat0 if ghat0 is None else ghat0)
        self.controller.reset()
        self.xhat, self.ghat, self.u = self.observer.xhat.copy(), None, None

    def known_input(self, t: float) -> np.ndarray:
        """f averaged over [t, t + Ts] (Simpson; the end point's left limit)."""
        Ts = self.Ts
        f = self._f_at
        return (f(t, False) + 4.0 * f(t + 0.5 * Ts, False) + f(t + Ts, True)) / 6.0

    def _f_at(self, t: float, left: bool) -> np.ndarray:
        """f(t), or its left limit (``from_problem(f_at=...)`` replaces it)."""
        return self.problem.signals.evaluate("f", [t], self.params, left=left)[0]

    def step(self, t: float, y, mode: int) -> np.ndarray:
        """The input u_k for the sample (t_k, y_k) with the believed ``mode`` (1..N).

        Afterwards ``xhat`` and ``ghat`` are the estimates u was computed from (the
        ``xhat:``/``ghat:`` columns of ``trajectory.csv`` at that sample).
        """
        N, p = self.n_modes, self.system.p
        if isinstance(mode, bool) or not isinstance(mode, (int, np.integer)) \
                or not 1 <= mode <= N:
            raise UsageError(f"mode = {mode!r}: must be an integer in 1..{N} (modes are "
                             "numbered from 1)")
        y = np.asarray(y, float)
        if y.shape != (p,):
            raise UsageError(f"y: {y.size} values of shape {y.shape}; the measurement has "
                             f"p = {p} components (rows of C)")
        i = int(mode) - 1
        xhat, ghat = self.observer.correct(y, i)
        f = self.known_input(float(t))
        u = self.controller.step(xhat, ghat, i, f)
        self.xhat, self.ghat, self.u = xhat.copy(), ghat.copy(), u
        self.observer.predict(u + f)
        return u

    def to_iosys(self, name: str = "flight_computer"):
        """This flight computer as a discrete-time ``control.NonlinearIOSystem`` (dt = Ts;
        inputs: the p measured outputs and the mode, 1..N; outputs: the m inputs u). Needs
        the optional python-control package (``pip install 'mjftc[control]'``)."""
        from .integrations.control import flight_computer_iosys

        return flight_computer_iosys(self, name=name)
