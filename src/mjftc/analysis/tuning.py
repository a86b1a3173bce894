"""Baseline tuning of the comparisons (Section 4): equal secant bandwidth.

The baselines are never tuned by hand. Every law shares with the NFTSM the reaching rate
``epsilon``, the switching gain ``eta``, its boundary layer, ``chi`` and ``z2_floor``; the one
free gain of each baseline is set so that its *nominal sliding phase* (no disturbance, perfect
estimates, on s = 0) takes the NFTSM's time T_s to bring |z1| from the initial amplitude A to
the settle band b (``simulation.settle_band``):

    T_s = int_b^A dz / ( (k2 (z + k1^-1 z^gamma))^(q/p) + chi z )       (NFTSM, eq. (32), s = 0)

i.e. the same average exponential rate ("secant bandwidth") c_eq = ln(A / b) / T_s. Then

- ``smc``: slope c = c_eq (on s = z1' + c z1 = 0, z1 decays as exp(-c t): A -> b in T_s);
- ``ntsm``: k2 solves int_b^A dz / ((k2 z)^(q/p) + chi z) = T_s (per axis);
- ``pd``: closed-loop poles at -c_eq and -epsilon: kp = c_eq epsilon, kd = c_eq + epsilon
  (the linear law that "reaches" at epsilon and "slides" at c_eq). With eta = 0 this is the
  SMC law exactly (a linear surface without switching is a PD), so the two rows coincide.

A is the largest |x1(0) - x_d| over the axes (the slowest axis; NTSM's k2 is matched per axis
with each axis's own A), floored at 10 b. A gain the scenario sets explicitly (present in
``controller.model_fields_set``) and meant for that law is kept: ``c`` for SMC, ``kp``/``kd``
for PD, ``k2`` for NTSM only when the scenario's own law is ``ntsm`` (otherwise ``k2`` is the
NFTSM's gain and serves as the reference).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..scenario.schema import Scenario

__all__ = ["sliding_time", "tune_baselines"]


def _as_axes(v, k):
    a = np.asarray(v, float)
    return np.full(k, float(a)) if a.ndim == 0 else a.astype(float)


def sliding_time(A: float, b: float, k2: float, pq: float, k1inv: float = 0.0,
                 gamma: float = 2.0, chi: float = 0.0) -> float:
    """Nominal time on the terminal surface s = 0 (eq. (32)) for |z1| to go from A to b.

    On s = z1 + k1^-1 sig(z1)^gamma + k2^-1 sig(z2)^(p/q) = 0 with z1' = z2 - chi z1:
    z1' = -(k2 (z1 + k1^-1 z1^gamma))^(q/p) - chi z1 for z1 > 0. ``k1inv = 0`` is the NTSM.
    """
    from scipy.integrate import quad

    def inv_rate(z):
        return 1.0 / ((k2 * (z + k1inv * z**gamma)) ** (1.0 / pq) + chi * z)

    val, _ = quad(inv_rate, b, A, limit=200)
    return float(val)


def tune_baselines(ctrl, x0, xd, band: float) -> dict:
    """The equal-secant-bandwidth rule (module docstring) from the NFTSM gains in ``ctrl``.

    Returns ``{"A": .., "b": .., "T_s": .., "c_eq": .., "smc": {"c"}, "ntsm": {"k2"},
    "pd": {"kp", "kd"}}``; ``ntsm.k2`` is a list, one per axis.
    """
    from scipy.optimize import brentq

    from ..control import CONTROLLERS

    if ctrl.law != "nftsm":  # the reference: the NFTSM with the gains the two laws share
        ctrl = CONTROLLERS.params_for("nftsm", ctrl)
    xd = np.asarray(xd, float)
    k = xd.size
    amp = np.maximum(np.abs(np.asarray(x0, float)[:k] - xd), 10.0 * band)
    k1inv = 1.0 / _as_axes(ctrl.k1, k)
    k2 = _as_axes(ctrl.k2, k)
    pq, gam, chi, eps = ctrl.p / ctrl.q, float(ctrl.gamma), float(ctrl.chi), float(ctrl.epsilon)
    Ts = np.array([sliding_time(amp[a], band, k2[a], pq, k1inv[a], gam, chi) for a in range(k)])
    k2_ntsm = []
    for a in range(k):
        def f(logk, a=a):
            return sliding_time(amp[a], band, math.exp(logk), pq, 0.0, gam, chi) - Ts[a]
        k2_ntsm.append(float(math.exp(brentq(f, math.log(k2[a]) - 20, math.log(k2[a]) + 20,
                                             xtol=1e-10))))
    w = int(np.argmax(amp))
    c_eq = math.log(amp[w] / band) / Ts[w]
    return {"A": float(amp[w]), "b": float(band), "axis": w, "T_s": float(Ts[w]),
            "c_eq": float(c_eq), "smc": {"c": c_eq}, "ntsm": {"k2": k2_ntsm},
            "pd": {"kp": c_eq * eps, "kd": c_eq + eps}}


#: the gains the rule sets, per baseline law (a law not listed keeps its scenario gains)
TUNED_GAINS = {"smc": ("c",), "ntsm": ("k2",), "pd": ("kp", "kd")}


def _apply_tuning(sc: Scenario, law: str, rule: dict, base_law: str) -> str:
    """Set the rule's gains of ``law`` on ``sc.controller`` unless the file set them."""
    ctrl = sc.controller
    explicit = ctrl.model_fields_set
    if law == "nftsm":
        return "scenario"
    if law not in TUNED_GAINS:
        return f"scenario (no tuning rule for law {law!r})"
    if law == "ntsm" and base_law == "ntsm" and "k2" in explicit:
        return "scenario (k2 set explicitly)"
    keys = TUNED_GAINS[law]
    if law != "ntsm" and any(kk in explicit for kk in keys):
        return f"scenario ({', '.join(kk for kk in keys if kk in explicit)} set explicitly)"
    parts = []
    for kk in keys:
        v = rule[law][kk]
        setattr(ctrl, kk, v)
        parts.append(f"{kk}=" + ("[" + ", ".join(f"{x:.4g}" for x in v) + "]"
                                 if isinstance(v, list) else f"{v:.4g}"))
    return "rule: " + " ".join(parts)


def _rule_text(variants: Sequence) -> str:
    """The tuning rule and its numbers for the scenario of ``variants[0]``, in words
    (``comparison.md``, ``summary.md``)."""
    sc = variants[0].scenario
    from ..api import prepare

    _, pb = prepare(sc)
    r = tune_baselines(sc.controller, pb.x0, pb.xd, sc.simulation.settle_band)
    # the unit of z1 = x1 - x_d: the tracked states' (quadrotor: rad)
    xu = " | ".join(dict.fromkeys(u or "-" for u in pb.system.state_units[:pb.second_order.k]))
    return ("Baseline tuning (equal secant bandwidth, `mjftc.analysis.tuning.tune_baselines`): "
            f"the NFTSM's nominal sliding phase takes T_s = {r['T_s']:.4g} s to bring |z1| from "
            f"A = {r['A']:.4g} {xu} to the band b = {r['b']:.4g} {xu}, an average rate "
            f"c_eq = ln(A/b)/T_s = {r['c_eq']:.4g} 1/s. SMC: c = c_eq; NTSM: k2 per axis "
            "with the same nominal sliding time ("
            + ", ".join(f"{x:.4g}" for x in r["ntsm"]["k2"]) + ");"
            f" PD: poles -c_eq and -epsilon (kp = {r['pd']['kp']:.4g}, kd = {r['pd']['kd']:.4g})."
            " All share epsilon, eta, the boundary layer, chi and z2_floor with the NFTSM. "
            "Gains a scenario sets explicitly are kept (see the `tuning` column). With eta = 0 "
            "SMC and PD are the same linear law, so their rows coincide.")
