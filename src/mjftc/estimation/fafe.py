"""The adaptive observer (26) with fast adaptive fault estimation (28), as a component.

The equations and their sampled-data form are in :mod:`mjftc.estimation.adaptive`; this
module holds the ``[observer]`` section (:class:`FAFEParams`), the numpy reference of one
flight-computer cycle (:class:`FAFEObserver`: :meth:`~FAFEObserver.correct` at the sample,
:meth:`~FAFEObserver.predict` to the next) and the kernel code of both halves.

``law = "conventional"`` is the paper's comparison (its ref. [42]): the gains designed for
this ``zeta`` (same L_i, T_i, Lambda) run with zeta = 0. For a conventional observer
designed as such, use ``law = "fafe"`` with ``zeta = 0``.
"""

from __future__ import annotations

import math
from typing import ClassVar, Literal

import numpy as np
from pydantic import Field, model_validator

from ..components import Component, Registry, Strict
from .adaptive import discretize_observer

__all__ = ["OBSERVERS", "fafe_correct", "fafe_predict", "ObserverLaw", "ObserverParams",
           "FAFEParams", "FAFEObserver", "ConventionalObserver"]

#: every observer law, by ``observer.law``
OBSERVERS = Registry("observer law", "observer", "law", "fafe")


def fafe_correct(C, K, zeta: float, xhat, eta, first: bool, y):
    """The FAFE estimates at a sample with one mode's matrices (pure): e_y = y - C xhat,
    s = K e_y (K = Lambda T_i), on the first sample eta -> eta - zeta s (so that ghat_0 is
    the given initial estimate), ghat = eta + zeta s (eq. (28) integrated).
    Returns (ghat, eta, e_y)."""
    ey = np.asarray(y, float) - C @ np.asarray(xhat, float)
    s = K @ ey
    eta = np.asarray(eta, float)
    if first:
        eta = eta - zeta * s
    return eta + zeta * s, eta, ey


def fafe_predict(Phi, Gu, Ge, xhat, eta, v, ey):
    """The observer state z = [xhat; eta] at the next sample with one mode's matrices
    (pure): z = Phi z + Gu v + Ge e_y, v = u + f held. Returns (xhat, eta)."""
    n = len(xhat)
    z = np.concatenate([np.asarray(xhat, float), np.asarray(eta, float)])
    z = Phi @ z + Gu @ np.asarray(v, float) + Ge @ ey
    return z[:n], z[n:]


class ObserverParams(Strict):
    """Base of the ``[observer]`` sections."""

    law: str


class FAFEParams(ObserverParams):
    """``[observer]`` with ``law = "fafe"``: the FAFE law (28) and how its gains are made.

    ``design``: ``"poles"`` (extended-state pole placement, :mod:`mjftc.design.poles`),
    ``"lmi"`` (Theorem 1), ``"lmi-mode-independent"`` (one gain set from a common Lyapunov
    matrix, certified for any generator; for ``mode_information = "unknown"``),
    ``"lmi-asynchronous"`` (gains per detected mode for a detector of mean delay
    ``detector_delay`` and false-alarm rate ``detector_false_alarm``;
    :mod:`mjftc.design.asynchronous`) or ``"file"`` (``gains_file``).
    """

    law: Literal["fafe"] = "fafe"
    zeta: float = Field(1.0, ge=0, description="s, FAFE derivative weight (Section 4: 1)")
    design: Literal["poles", "lmi", "lmi-mode-independent", "lmi-asynchronous",
                    "file"] = "poles"
    gains_file: str | None = None
    poles: list[float] | None = Field(None, description="1/s, n + r augmented error poles")
    Lambda: float = Field(1.0, gt=0, description="scale of Lambda = Lambda * I")
    lmi_margin: float = Field(1e-3, ge=0)
    lmi_decay: float = Field(0.0, ge=0, description="1/s")
    lmi_max_decay: bool = Field(True, description="design = 'lmi': maximise the decay rate")
    lmi_lambda: float = Field(1000.0, gt=0, description="design = 'lmi': fastest fault-channel "
                              "rate Lambda_scale (1/s) that sets Lambda (design/lmi.py)")
    detector_delay: float | None = Field(None, gt=0, description="s, design = "
                                         "'lmi-asynchronous': mean detection delay tau_d "
                                         "(default: mode_information.delay)")
    detector_false_alarm: float = Field(0.0, ge=0, description="1/s, design = "
                                        "'lmi-asynchronous': rate of reporting each wrong mode")

    @model_validator(mode="after")
    def _file(self):
        if self.design == "file" and not self.gains_file:
            raise ValueError("design = 'file' needs gains_file = 'path/to/gains.json'")
        if self.poles is not None and any((not math.isfinite(p)) or p >= 0 for p in self.poles):
            raise ValueError(f"poles = {self.poles}: every pole must be a finite negative "
                             "number (1/s)")
        return self


class ConventionalParams(FAFEParams):
    """``[observer]`` with ``law = "conventional"``: FAFE's gains run with zeta = 0."""

    law: Literal["conventional"] = "conventional"


class ObserverLaw(Component):
    """An observer law: the gains' zeta it runs with, a numpy cycle and its kernel code."""

    Params: ClassVar[type[ObserverParams]]

    @classmethod
    def run_zeta(cls, params) -> float:
        """The zeta the observer runs with (the design may use another)."""
        return float(params.zeta)

    @classmethod
    def design_poles(cls, params, n: int, r: int, Ts: float) -> np.ndarray:
        """The poles ``design = "poles"`` places when ``observer.poles`` is not given."""
        from ..design.poles import default_poles

        return default_poles(n, r, params.zeta, Ts)


@OBSERVERS.register
class FAFEObserver(ObserverLaw):
    """The sampled FAFE observer of one flight computer (one run, numpy).

    Parameters
    ----------
    system : MarkovJumpSystem
    gains : ObserverGains
        L_i, T_i, Lambda and the zeta it runs with.
    Ts : float
        Control period (s).

    A cycle at t_k: ``xhat, ghat = obs.correct(y_k, mode)`` (the estimates of t_k, from the
    measurement and the mode the computer believes), then ``obs.predict(u_k + f_k)`` (the
    observer state z = [xhat; eta] over [t_k, t_k + Ts], eq. (26) exact with u + f and
    e_y held, :mod:`mjftc.estimation.adaptive`).
    """

    name = "fafe"
    Params = FAFEParams
    summary = "adaptive observer (26) with fast adaptive fault estimation (28)"

    def __init__(self, system, gains, Ts: float):
        self.system, self.gains, self.Ts = system, gains, float(Ts)
        self.zeta = float(gains.zeta)
        self.K = np.einsum("ab,ibp->iap", gains.Lambda, gains.T)  # Lambda T_i
        self.Phi, self.Gu, self.Ge = discretize_observer(
            system.A, system.B, system.C, system.F, gains.L, self.K, self.zeta, self.Ts)
        self.reset(np.zeros(system.n), np.zeros(system.r))

    def reset(self, xhat0, ghat0) -> None:
        """Initial estimates; the first :meth:`correct` returns ghat0 as ghat."""
        self.xhat = np.array(xhat0, float)
        self.eta = np.array(ghat0, float)
        self._first, self._pending = True, None

    def correct(self, y, mode: int):
        """The estimates (xhat_k, ghat_k) at the sample: e_y = y - C_i xhat,
        ghat = eta + zeta Lambda T_i e_y (eq. (28) integrated). ``mode`` 0-based."""
        self.ghat, self.eta, ey = fafe_correct(self.system.C[mode], self.K[mode], self.zeta,
                                               self.xhat, self.eta, self._first, y)
        self._first = False
        self._pending = (mode, ey)
        return self.xhat, self.ghat

    def predict(self, v) -> None:
        """Propagate z = [xhat; eta] to the next sample with the input v = u + f held."""
        if self._pending is None:
            raise RuntimeError("predict() before correct(): give the sample first")
        mode, ey = self._pending
        self.xhat, self.eta = fafe_predict(self.Phi[mode], self.Gu[mode], self.Ge[mode],
                                           self.xhat, self.eta, v, ey)
        self._pending = None

    # ------------------------------------------------------------------ kernel code
    @staticmethod
    def emit_correct(e, ind, ctx) -> None:
        """Kernel lines of :meth:`correct` for one lane (inputs x_j, xh_j in registers)."""
        st = ctx.st
        n, p = st.n, st.p
        for j in range(n):
            e(f"d_{j} = x_{j} - xh_{j}", ind)
        for a in range(p):
            ctx.sum(e, ind, f"ey_{a}", "0.0", [ctx.term("C", a, j, f"d_{j}") for j in range(n)])
            e(f"{ctx.w('EY', a)} = ey_{a}", ind)
        FAFEObserver._emit_fault_estimate(e, ind, ctx)

    @staticmethod
    def _emit_fault_estimate(e, ind, ctx) -> None:
        """ghat_k = eta_k + zeta K_i e_y,k (eq. (28) integrated), from the lane's ey_a; at
        k = 0 eta_0 is set so that ghat_0 is the given value."""
        st = ctx.st
        for i in range(st.r):
            ctx.sum(e, ind, f"s_{i}", "0.0",
                    [ctx.term("K", i, j, f"ey_{j}") for j in range(st.p)])
            e(f"e_{i} = {ctx.w('ETAH', i)}", ind)
            e(f"e_{i} = e_{i} - zeta * s_{i} if kz else e_{i}", ind)
            e(f"{ctx.w('ETAH', i)} = e_{i}", ind)
            e(f"{ctx.w('GH', i)} = e_{i} + zeta * s_{i}", ind)

    @staticmethod
    def emit_correct_measured(e, ind, ctx, y) -> None:
        """Kernel lines of :meth:`correct` for one lane from what the computer measured
        (``y(a)``: the expression of output a; sensors with noise and delay, the rotor
        vehicle's kernel), the lane's xh_j in registers: e_y = y - C_i xhat."""
        st = ctx.st
        n, p = st.n, st.p
        for a in range(p):
            ctx.sum(e, ind, "cx", "0.0", [ctx.term("C", a, j, f"xh_{j}") for j in range(n)])
            e(f"ey_{a} = {y(a)} - cx", ind)
            e(f"{ctx.w('EY', a)} = ey_{a}", ind)
        FAFEObserver._emit_fault_estimate(e, ind, ctx)

    @staticmethod
    def emit_predict(e, ctx) -> None:
        """Kernel lane loop of :meth:`predict`."""
        st = ctx.st
        n, m, r, p = st.n, st.m, st.r, st.p
        e("for q in range(nl):")
        ctx.load(e, 1, ("XH", "xh", n), ("ETAH", "e", r), ("UF", "uf", m), ("EY", "ey", p))
        for i in range(n + r):
            terms = [ctx.term("Phi", i, j, f"xh_{j}") for j in range(n)]
            terms += [ctx.term("Phi", i, n + j, f"e_{j}") for j in range(r)]
            terms += [ctx.term("Gu", i, j, f"uf_{j}") for j in range(m)]
            terms += [ctx.term("Ge", i, j, f"ey_{j}") for j in range(p)]
            ctx.sum(e, 1, f"z_{i}", "0.0", terms)
        for i in range(n):
            e(f"{ctx.w('XH', i)} = z_{i}", 1)
        for i in range(r):
            e(f"{ctx.w('ETAH', i)} = z_{n + i}", 1)


@OBSERVERS.register
class ConventionalObserver(FAFEObserver):
    """The conventional adaptive law as the paper compares it: FAFE's gains, zeta = 0."""

    name = "conventional"
    Params = ConventionalParams
    summary = "conventional adaptive observer (the paper's ref. [42]): FAFE's gains, zeta = 0"

    @classmethod
    def run_zeta(cls, params) -> float:
        return 0.0


from . import eso  # noqa: E402, F401  (registers law "eso", a subclass of FAFEObserver)
