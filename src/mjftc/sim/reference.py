"""The closed loop in plain numpy, one run: the oracle the compiled kernel is tested against.

The flight computer is :class:`mjftc.FlightComputer` (the components' numpy ``step``s); the
plant's right-hand side is the plant kind's numpy ``rhs``, integrated as the kernel does it,
written out independently:

- one control interval [t_k, t_k + Ts] is cut into segments at the mode switches and the
  signal breaks inside it (a switch exactly at t_{k+1} holds from t_{k+1});
- each segment [a, b] takes ``S`` classic RK4 steps of h = (b - a) / S, the forcing
  B_i (u + f(t)) + F_i g(t) evaluated at the stage times, each step's end at the signals'
  left limit and the last one exactly at b;
- the measurement at t_k is y_k = C_i x(t_k), i the mode at t_k.

It is slow (a Python loop over samples) and meant for tests and for reading.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.markov import ModePath

__all__ = ["ReferenceRun", "reference_run"]


@dataclass
class ReferenceRun:
    """One run's samples: ``t`` (K+1,), ``mode`` (K+1,) 0-based, ``x``/``xhat`` (K+1, n),
    ``g``/``ghat`` (K+1, r), ``u`` (K+1, m): the kernel's record layout for one run."""

    t: np.ndarray
    mode: np.ndarray
    x: np.ndarray
    xhat: np.ndarray
    g: np.ndarray
    ghat: np.ndarray
    u: np.ndarray


def _cuts(t0: float, t1: float, path: ModePath, breaks: np.ndarray) -> list[float]:
    inner = [s for s in path.times[1:] if t0 < s < t1] + [b for b in breaks if t0 < b < t1]
    return [t0, *sorted(set(inner)), t1]


def _rk4(x, a, b, S, rhs):
    """S classic RK4 steps over [a, b]; ``rhs(t, x, end)``, ``end`` for a step's end."""
    h = (b - a) / S
    for st in range(S):
        ts = a + st * h
        te = b if st == S - 1 else min(a + (st + 1) * h, b)
        k1 = rhs(ts, x, False)
        k2 = rhs(ts + 0.5 * h, x + 0.5 * h * k1, False)
        k3 = rhs(ts + 0.5 * h, x + 0.5 * h * k2, False)
        k4 = rhs(te, x + h * k3, True)
        x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


def reference_run(problem, seed: int, run: int = 0, path: ModePath | None = None) -> ReferenceRun:
    """Simulate run ``run`` of ``problem`` (its draws from ``run_rng(seed, run)``; ``path``
    overrides the mode path) with the numpy flight computer and plant."""
    from ..flight import FlightComputer
    from ..model.plants import PLANTS

    _, x0, prm, drawn = problem.draw_run(seed, run)
    path = drawn if path is None else path
    fc = FlightComputer.from_problem(problem, params=prm)
    sysm, sig = problem.system, problem.signals
    plant = PLANTS.get(problem.scenario.plant.kind)
    S, Ts, K = int(problem.scenario.simulation.substeps), problem.Ts, problem.nsteps
    breaks = sig.breaks()
    n, m, r = sysm.n, sysm.m, sysm.r
    out = ReferenceRun(np.arange(K + 1) * Ts, np.zeros(K + 1, int), np.zeros((K + 1, n)),
                       np.zeros((K + 1, n)), np.zeros((K + 1, r)), np.zeros((K + 1, r)),
                       np.zeros((K + 1, m)))
    x = np.array(x0, float)
    for k in range(K + 1):
        t = k * Ts
        i = int(path.mode_at(t))
        u = fc.step(t, sysm.C[i] @ x, i + 1)
        out.mode[k], out.x[k], out.xhat[k], out.ghat[k], out.u[k] = i, x, fc.xhat, fc.ghat, u
        out.g[k] = sig.evaluate("g", [t], prm)[0]
        if k == K:
            break
        cuts = _cuts(t, (k + 1) * Ts, path, breaks)
        for a, b in zip(cuts[:-1], cuts[1:], strict=True):
            j = int(path.mode_at(a))

            def rhs(ts, z, end, j=j, u=u):
                f = sig.evaluate("f", [ts], prm, left=end)[0]
                g = sig.evaluate("g", [ts], prm, left=end)[0]
                return plant.rhs(sysm, j, z, u + f, g)

            x = _rk4(x, a, b, S, rhs)
    return out
