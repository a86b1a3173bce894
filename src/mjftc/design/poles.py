"""A simple, documented observer design: extended-state pole placement per mode.

Treat g as a constant extra state and place the poles of the augmented error dynamics.
For the conventional law (zeta = 0) the error matrix of
:func:`mjftc.estimation.adaptive.error_matrix` is the extended-state observer matrix

    M_0(L, K) = [[A - L C, F], [-K C, 0]].

With zeta > 0 the change of variables eps_g = e_g + zeta K C e gives
M_zeta(L, K) ~ M_0(L + zeta F K, K) (similar matrices), so the FAFE law with gains (L, K) has
exactly the poles of the extended-state observer with gains (L + zeta F K, K). The design
therefore places the poles with scipy's ``place_poles`` on (A_aug^T, C_aug^T), giving
(L_eso, K), and sets L = L_eso - zeta F K, K = Lambda T with Lambda = lambda I, T = K / lambda.
The designed poles are those of the scenario's law; the same L, T, Lambda with zeta = 0 (the
conventional comparison) have other poles, which ``mjftc verify`` reports.
"""

from __future__ import annotations

import numpy as np
import scipy.signal

from ..errors import DesignInfeasible
from ..estimation.gains import ObserverGains

__all__ = ["default_poles", "place_observer"]


def default_poles(n: int, r: int, zeta: float, Ts: float = 1e-3) -> np.ndarray:
    """The default pole rule (used when a scenario gives no ``observer.poles``).

    n state-error poles spread over [-0.2/Ts, -0.4/Ts] (-200..-400 1/s at 1 kHz: fast
    against the plant, slow enough that the sampled map stays a faithful image of the design,
    |lambda| Ts <= 0.4), and r fault-channel poles at -1/zeta.
    Why -1/zeta: the FAFE estimate is ghat = eta + zeta eta', where eta is the g-estimate of
    the equivalent extended-state observer (module docstring). If eta lags g by exactly a
    first-order lag 1/(1 + zeta s), then ghat = g: the derivative term cancels the lag. With
    fast g-poles instead, ghat ~ g + zeta g' (a lead error of zeta g'; 2.5 N m for the
    paper's 0.8 sin(pi t) fault with zeta = 1). For zeta = 0 the g-poles are placed at -50 1/s.
    """
    gp = -1.0 / zeta if zeta > 0 else -50.0
    return np.concatenate([-np.linspace(0.2, 0.4, n) / Ts, np.full(r, gp)])


def place_observer(system, poles, zeta: float, lam: float = 1.0) -> ObserverGains:
    """Per-mode gains placing the augmented error poles of the FAFE observer at ``poles``."""
    N, n, p, r = system.n_modes, system.n, system.p, system.r
    poles = np.asarray(poles, dtype=float)
    if poles.shape != (n + r,):
        raise DesignInfeasible(f"observer.poles: {poles.size} poles given; the augmented "
                               f"error dynamics has n + r = {n + r} (n = {n} states, "
                               f"r = {r} fault channels)")
    L = np.empty((N, n, p))
    T = np.empty((N, r, p))
    for i in range(N):
        Aa = np.zeros((n + r, n + r))
        Aa[:n, :n] = system.A[i]
        Aa[:n, n:] = system.F[i]
        Ca = np.hstack([system.C[i], np.zeros((p, r))])
        try:
            res = scipy.signal.place_poles(Aa.T, Ca.T, poles)
        except ValueError as exc:
            raise DesignInfeasible(
                f"observer.poles: cannot place the poles in mode {i + 1} ({exc}); the "
                "augmented pair (A_aug, C_aug) must be observable: measure more outputs "
                "(e.g. plant.measure = 'angles_and_rates') or use fewer repeated poles") from None
        Kaug = res.gain_matrix.T  # (n + r, p)
        Leso, Kg = Kaug[:n], Kaug[n:]
        L[i] = Leso - zeta * system.F[i] @ Kg
        T[i] = Kg / lam
    return ObserverGains(L, T, lam * np.eye(r), float(zeta),
                         design={"method": "poles", "poles": poles.tolist(),
                                 "zeta_designed_for": float(zeta), "lambda": float(lam)})
