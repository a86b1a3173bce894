"""The extended-state observer (``observer.law = "eso"``), as a component: the linear
observer of the design model (13) extended by the fault channels as constant states,

    xhat' = A_i xhat + B_i (u + f) + F_i ghat + L_i (y - C_i xhat),
    ghat' = K_i (y - C_i xhat),

which is the conventional law (26)-(27) (zeta = 0: ghat = eta) with gains of its own: the
n + r poles of its error matrix [[A - L C, F], [-K C, 0]] (:mod:`mjftc.design.poles`) spread
evenly over [-1.5 omega_o, -omega_o], omega_o = ``bandwidth`` (rad/s; distinct poles, since
scipy's ``place_poles`` cannot place one pole more often than there are outputs). The
bandwidth rule is Gao's (2003) parameterisation of an ESO by one number, spread slightly.

Its sampled form and kernel code are FAFE's with zeta = 0 (:class:`FAFEObserver`: exact
propagation of z = [xhat; ghat] with u + f and e_y held), so a kernel compiled for FAFE
serves it (the same generated source).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from .fafe import OBSERVERS, FAFEObserver, FAFEParams

__all__ = ["ESOParams", "ExtendedStateObserver"]


class ESOParams(FAFEParams):
    """``[observer]`` with ``law = "eso"``: the bandwidth omega_o (rad/s) sets the gains."""

    law: Literal["eso"] = "eso"
    zeta: float = Field(0.0, ge=0, le=0, description="s, none: the ESO's ghat is its state")
    bandwidth: float = Field(50.0, gt=0, description="rad/s, omega_o: the error poles lie "
                             "in [-1.5 omega_o, -omega_o]")


@OBSERVERS.register
class ExtendedStateObserver(FAFEObserver):
    """The extended-state observer: FAFE's structure with zeta = 0 and bandwidth gains."""

    name = "eso"
    Params = ESOParams
    summary = "extended-state observer (g as constant states), poles by bandwidth"

    @classmethod
    def run_zeta(cls, params) -> float:
        return 0.0

    @classmethod
    def design_poles(cls, params, n: int, r: int, Ts: float) -> np.ndarray:
        """The n + r error poles: evenly over [-1.5 omega_o, -omega_o]."""
        return -float(params.bandwidth) * np.linspace(1.0, 1.5, n + r)
