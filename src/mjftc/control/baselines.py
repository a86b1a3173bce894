"""Baseline controller laws for comparisons: linear sliding mode and PD.

``smc``: linear surface s = z1' + c z1; a_des = -c z1' - epsilon s - eta sat(s/phi).

``pd``: a_des = -kp z1 - kd z1'.

Both act through the same input map as every law (:mod:`mjftc.control.base`).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from .base import CONTROLLERS, ControllerLaw, ControllerParams, ReachingGains, sat

__all__ = ["SMC", "PD", "SMCParams", "PDParams"]


class SMCParams(ReachingGains):
    """``[controller]`` with ``law = "smc"``."""

    law: Literal["smc"] = "smc"
    c: float = Field(5.0, gt=0, description="1/s, slope of the linear SMC surface")


class PDParams(ControllerParams):
    """``[controller]`` with ``law = "pd"``."""

    law: Literal["pd"] = "pd"
    kp: float = Field(25.0, gt=0, description="1/s^2, PD proportional gain")
    kd: float = Field(10.0, gt=0, description="1/s, PD derivative gain")


@CONTROLLERS.register
class SMC(ControllerLaw):
    """Conventional sliding mode on a linear surface."""

    name = "smc"
    Params = SMCParams
    summary = "sliding mode on the linear surface s = z1' + c z1"
    kernel_names = ("c", "eps", "eta", "phi")

    def kernel_values(self):
        c = self.params
        return np.array([np.full(self.k, float(v))
                         for v in (c.c, c.epsilon, c.eta, c.boundary_layer)])

    def accel(self, z1, z1d):
        c = self.params
        s = z1d + c.c * z1
        return -c.c * z1d - c.epsilon * s - c.eta * sat(s / c.boundary_layer)

    @classmethod
    def emit(cls, a, v):
        return [f"sm = z1d_{a} + {v('c')} * z1_{a}",
                f"ad_{a} = (-{v('c')} * z1d_{a} - {v('eps')} * sm - {v('eta')} * "
                f"min(1.0, max(-1.0, sm / {v('phi')})))"]


@CONTROLLERS.register
class PD(ControllerLaw):
    """Proportional-derivative law on the tracking error."""

    name = "pd"
    Params = PDParams
    summary = "proportional-derivative, a_des = -kp z1 - kd z1'"
    kernel_names = ("kp", "kd")

    def kernel_values(self):
        return np.array([np.full(self.k, float(self.params.kp)),
                         np.full(self.k, float(self.params.kd))])

    def accel(self, z1, z1d):
        return -self.params.kp * z1 - self.params.kd * z1d

    @classmethod
    def emit(cls, a, v):
        return [f"ad_{a} = -{v('kp')} * z1_{a} - {v('kd')} * z1d_{a}"]
