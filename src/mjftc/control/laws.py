"""Sliding-mode control laws (eqs. (29)-(37)) and baselines, as one parametric family.

Per axis a of the second-order form x1' = x2, x2' = A21 x1 + A22 x2 + B2 (u + f) + F2 g
(eq. (29)), with the constant set-point x_d: z1 = x1 - x_d, z1' = x2, and the virtual control
w = -chi z1 of eq. (30), z2 = x2 - w = z1' + chi z1. Every law gives a desired acceleration
a_des = x2', and the input is (eqs. (34)-(35), with the estimates, mode i known)

    u = B2_i^+ (a_des - A21_i xhat1 - A22_i xhat2 - F2_i ghat) - f(t).

Laws (``controller.law``):

``nftsm`` (ours). Surface (32): s = z1 + k1^-1 sig(z1)^gamma + k2^-1 sig(z2)^(p/q). Asking
z2' = v with

    v = -(q/p) k2 [sig(z2)^(2-p/q) - chi z1 |z2|_d^(1-p/q)] (1 + gamma k1^-1 |z1|^(gamma-1))
        - (q/p) k2 |z2|_d^(1-p/q) (epsilon s + eta sat(s/phi))

gives s' = -(|z2| / |z2|_d)^(p/q-1) (epsilon s + eta sat(s/phi)) (+ the residual), so
s s' <= 0 and s' = -epsilon s as in the paper's proof wherever |z2| >> d.

Where the paper is singular (NOTES.md item 6): eq. (36)-(37) multiply by z2^(1-p/q),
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

``smc``: linear surface s = z1' + c z1; a_des = -c z1' - epsilon s - eta sat(s/phi).

``pd``: a_des = -kp z1 - kd z1'.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["LAWS", "ControlParams", "control_params"]

#: law name -> kernel code (see mjftc.sim.kernel)
LAWS = {"nftsm": 0, "ntsm": 1, "smc": 2, "pd": 3}


@dataclass(frozen=True)
class ControlParams:
    """Numbers the kernel needs for one law."""

    law: int
    xd: np.ndarray
    k1inv: np.ndarray
    k2: np.ndarray
    pq: float
    gamma: float
    epsilon: float
    chi: float
    eta: float
    phi: float
    z2_floor: float
    c: float
    kp: float
    kd: float

    @property
    def k2inv(self) -> np.ndarray:
        return 1.0 / self.k2


def _axes(v, k, name):
    from ..errors import ScenarioError

    a = np.full(k, float(v)) if np.ndim(v) == 0 else np.asarray(v, float)
    if a.shape != (k,):
        raise ScenarioError(f"controller.{name}: {len(a)} values for {k} axes; give one per "
                            "axis or a single number")
    return a.copy()


def control_params(ctrl, k: int, xd) -> ControlParams:
    """From the scenario's ``[controller]`` section and the number of axes k."""
    return ControlParams(
        law=LAWS[ctrl.law], xd=np.asarray(xd, float), k1inv=1.0 / _axes(ctrl.k1, k, "k1"),
        k2=_axes(ctrl.k2, k, "k2"), pq=ctrl.p / ctrl.q, gamma=float(ctrl.gamma),
        epsilon=float(ctrl.epsilon), chi=float(ctrl.chi), eta=float(ctrl.eta),
        phi=float(ctrl.boundary_layer), z2_floor=float(ctrl.z2_floor), c=float(ctrl.c),
        kp=float(ctrl.kp), kd=float(ctrl.kd))
