"""Nonsingular fast terminal sliding mode control, eqs. (30)-(37), and its NTSM baseline.

With the virtual control w = -chi z1 of eq. (30), z2 = x2 - w = z1' + chi z1. Surface (32):

    s = z1 + k1^-1 sig(z1)^gamma + k2^-1 sig(z2)^(p/q).

Asking z2' = v with

    v = -(q/p) k2 [sig(z2)^(2-p/q) - chi z1 |z2|_d^(1-p/q)] (1 + gamma k1^-1 |z1|^(gamma-1))
        - (q/p) k2 |z2|_d^(1-p/q) (epsilon s + eta sat(s/phi))

gives s' = -(|z2| / |z2|_d)^(p/q-1) (epsilon s + eta sat(s/phi)) (+ the residual), so
s s' <= 0 and s' = -epsilon s as in the paper's proof wherever |z2| >> d; a_des = v - chi z1'.

Where the paper is singular (NOTES.md item 6): eqs. (36)-(37) multiply by z2^(1-p/q),
1 - p/q < 0, unbounded at z2 = 0. We use the classic nonsingular form: z1' |z2|^(1-p/q) =
(z2 - chi z1) |z2|^(1-p/q) = sig(z2)^(2-p/q) - chi z1 |z2|^(1-p/q), whose first part is
bounded (2 - p/q > 0); the second part (only present when chi > 0) and the factor of the
reaching term (37) are regularised as |z2|_d^(1-p/q) = (z2^2 + d^2)^((1-p/q)/2) <= d^(1-p/q),
d = ``z2_floor``. (Dropping that factor from the reaching term instead leaves
s' = (p/q) k2^-1 |z2|^(p/q-1) (-epsilon s): the surface is then barely attractive near z2 = 0
and a residual of 1 % of g keeps the attitude 0.1-0.2 rad off in the paper scenario.)
Eq. (36)'s missing factor gamma (from differentiating sig(z1)^gamma) is restored.
So u is bounded for every state, z2 = 0 included.
With eta = 0 (the paper: no switching term) convergence is to a neighbourhood set by the
estimation residual F e_g (NOTES.md item 7).

``ntsm``: the same without the fast term (k1^-1 = 0): s = z1 + k2^-1 sig(z2)^(p/q).
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import Field, model_validator

from .base import CONTROLLERS, ControllerLaw, ReachingGains, axes, sat

__all__ = ["NFTSM", "NTSM", "NFTSMParams", "NTSMParams"]

#: added to |z| before its fractional power (the kernel's _TINY): log of zero never taken
TINY = 1e-300


def _check_gains(**gains):
    for name, v in gains.items():
        vals = v if isinstance(v, list) else [v]
        if any((not math.isfinite(x)) or x <= 0 for x in vals):
            raise ValueError(f"{name} = {v}: gains must be finite and > 0")


def _check_pq(p: int, q: int):
    if p <= 0 or q <= 0 or p % 2 == 0 or q % 2 == 0 or not (1 < p / q < 2):
        raise ValueError(f"p = {p}, q = {q}: p and q must be positive odd integers with "
                         "1 < p/q < 2 (e.g. p = 7, q = 5)")


class _TerminalParams(ReachingGains):
    p: int = 7
    q: int = 5
    k2: list[float] | float = Field(20.0, description="kappa_2, per axis")
    chi: float = Field(0.0, ge=0, description="1/s, virtual-control gain of eq. (30)")
    z2_floor: float = Field(0.01, gt=0, description="rad/s, regularisation of |z2|^(1-p/q)")


class NFTSMParams(_TerminalParams):
    """``[controller]`` with ``law = "nftsm"`` (Section 4: p = 7, q = 5, gamma = 2)."""

    law: Literal["nftsm"] = "nftsm"
    gamma: float = 2.0
    k1: list[float] | float = Field(1.0, description="kappa_1, per axis")

    @model_validator(mode="after")
    def _valid(self):
        _check_pq(self.p, self.q)
        if not self.gamma > self.p / self.q:
            raise ValueError(f"gamma = {self.gamma}: must exceed p/q = {self.p / self.q:.4g} "
                             "(Lemma 3)")
        _check_gains(k1=self.k1, k2=self.k2)
        return self


class NTSMParams(_TerminalParams):
    """``[controller]`` with ``law = "ntsm"``: the terminal surface without the fast term."""

    law: Literal["ntsm"] = "ntsm"

    @model_validator(mode="after")
    def _valid(self):
        _check_pq(self.p, self.q)
        _check_gains(k2=self.k2)
        return self


def _sig(z, a):
    return np.sign(z) * np.abs(z) ** a


@CONTROLLERS.register
class NFTSM(ControllerLaw):
    """The paper's controller, eqs. (30)-(37), in the bounded form of the module docstring."""

    name = "nftsm"
    Params = NFTSMParams
    summary = "nonsingular fast terminal sliding mode, eqs. (30)-(37) (ours)"
    kernel_names = ("ki", "k2", "k2i", "pq", "gam", "eps", "chi", "eta", "phi", "zfl2", "pw3")

    def _k1inv(self) -> np.ndarray:
        return 1.0 / axes(self.params.k1, self.k, "k1")

    def _gamma(self) -> float:
        return float(self.params.gamma)

    def kernel_values(self) -> np.ndarray:
        c, k = self.params, self.k
        k2 = axes(c.k2, k, "k2")
        pq = c.p / c.q
        zfl = float(c.z2_floor)
        rows = [self._k1inv(), k2, 1.0 / k2]
        rows += [np.full(k, v) for v in (pq, self._gamma(), float(c.epsilon), float(c.chi),
                                          float(c.eta), float(c.boundary_layer), zfl * zfl,
                                          0.5 * (1.0 - pq))]
        return np.array(rows)

    def accel(self, z1, z1d):
        c = self.params
        ki, k2 = self._k1inv(), axes(c.k2, self.k, "k2")
        pq, gam, chi = c.p / c.q, self._gamma(), float(c.chi)
        z2 = z1d + chi * z1
        s = z1 + ki * _sig(z1, gam) + (1.0 / k2) * _sig(z2, pq)
        reg = (z2**2 + c.z2_floor**2) ** ((1.0 - pq) / 2.0)
        core = _sig(z2, 2.0 - pq) - chi * z1 * reg
        fast = 1.0 + gam * ki * np.abs(z1) ** (gam - 1.0)
        reach = c.epsilon * s + c.eta * sat(s / c.boundary_layer)
        return -(k2 / pq) * (core * fast + reg * reach) - chi * z1d

    @classmethod
    def emit(cls, a, v):
        z1, z1d = f"z1_{a}", f"z1d_{a}"
        return [
            f"zz2 = {z1d} + {v('chi')} * {z1}",  # z2 = z1' + chi z1 (eq. (30))
            f"az1 = abs({z1})",
            "az2 = abs(zz2)",
            f"p1 = _spow(abs({z1}) + _TINY, {v('gam')})",  # |z1|^gamma
            f"p2 = _spow(abs(zz2) + _TINY, {v('pq')})",  # |z2|^(p/q)
            f"reg = _spow(zz2 * zz2 + {v('zfl2')}, {v('pw3')})",  # |z2|_d^(1-p/q)
            f"sm = ({z1} + {v('ki')} * math.copysign(p1, {z1}) + {v('k2i')} * "
            "math.copysign(p2, zz2))",
            # |z1|^(gamma-1) = |z1|^gamma / |z1|; |z2|^(2-p/q) = z2^2 / |z2|^(p/q)
            "pg1 = p1 / az1 if az1 > 1e-200 else 0.0",
            f"fast = 1.0 + {v('gam')} * {v('ki')} * pg1",
            "p22 = (az2 * az2) / p2 if az2 > 1e-200 else 0.0",
            f"core = math.copysign(p22, zz2) - {v('chi')} * {z1} * reg",
            f"vv = -({v('k2')} / {v('pq')}) * (core * fast + reg * ({v('eps')} * sm + "
            f"{v('eta')} * min(1.0, max(-1.0, sm / {v('phi')}))))",
            f"ad_{a} = vv - {v('chi')} * {z1d}",
        ]


@CONTROLLERS.register
class NTSM(NFTSM):
    """Nonsingular terminal sliding mode: the NFTSM without its fast term (k1^-1 = 0)."""

    name = "ntsm"
    Params = NTSMParams
    summary = "nonsingular terminal sliding mode (the NFTSM without k1^-1 sig(z1)^gamma)"

    def _k1inv(self) -> np.ndarray:
        return np.zeros(self.k)

    def _gamma(self) -> float:
        return 2.0  # multiplies k1^-1 = 0 only: any finite value gives the same bits
