"""Chattering of the control input, for every controller (``metrics.json`` "chattering").

Definitions, on the recorded uniform grid t (so a campaign's ``record_every`` coarsens them;
NaN samples after a divergence end a run's record):

- ``iadu_per_s``: the integral of |du| (IADU), i.e. the total variation of u summed over
  the m inputs, divided by the recorded duration (input unit per second; N m / s for
  torques). A switching term that flips at every sample makes it ~ 2 |u_switch| / Ts.
- ``iadu_per_s_per_input``: the same per input.
- ``hf_share``: the share of the energy of u's fluctuation (u minus its run mean, summed
  over inputs; Parseval on the one-sided periodogram) at frequencies above
  ``HF_CUTOFF`` = 50 Hz: what excites the structure and the motors rather than the
  attitude. None (NaN) when the recorded rate is 100 Hz or less (50 Hz is not resolved) or
  u is constant.
"""

from __future__ import annotations

import numpy as np

__all__ = ["HF_CUTOFF", "chattering_metrics", "hf_share"]

#: Hz, the frequency above which u's energy counts as chattering
HF_CUTOFF = 50.0


def hf_share(t, u, cutoff: float = HF_CUTOFF) -> float:
    """Share of the energy of u - mean(u) above ``cutoff`` Hz, u (T, m) on the uniform t."""
    u = np.asarray(u, float)
    T = u.shape[0]
    if T < 4:
        return np.nan
    dt = (t[-1] - t[0]) / (T - 1)
    if 1.0 / dt <= 2 * cutoff:
        return np.nan
    U = np.fft.rfft(u - u.mean(axis=0), axis=0)
    f = np.fft.rfftfreq(T, dt)
    w = np.full(f.size, 2.0)  # one-sided periodogram: each bin stands for +f and -f ...
    w[0] = 1.0
    if T % 2 == 0:
        w[-1] = 1.0  # ... except DC and Nyquist
    E = w[:, None] * np.abs(U) ** 2
    tot = E.sum()
    return float(E[f > cutoff].sum() / tot) if tot > 0 else np.nan


def chattering_metrics(t, u, tv: np.ndarray | None = None) -> dict:
    """``{"iadu_per_s": (R,), "iadu_per_s_per_input": (R, m), "hf_share": (R,)}`` for u of
    shape (runs, time, m) on the recorded grid t (module docstring). ``tv``: the (R, m)
    total variations per second when the caller has them
    (:mod:`mjftc.analysis.metrics_kernel`), NaN where a run's finite record is shorter
    than two samples."""
    t = np.asarray(t, float)
    u = np.asarray(u, float)
    R, T, m = u.shape
    given = tv is not None
    tv = np.ascontiguousarray(tv, float) if given else np.full((R, m), np.nan)
    hf = np.full(R, np.nan)
    whole = np.isfinite(u).all(axis=(1, 2))
    if T >= 2 and whole.any():
        # the runs whose record is whole, all at once: the same differences, and each
        # (run, input)'s sum over time taken sample after sample, as numpy's axis-0 sum of
        # one run's (T - 1, m) block takes it (not pairwise): the same bits (tested), 28 ->
        # 4 ms for a chunk of 256 runs (measured)
        if not given:
            uw = u if whole.all() else u[whole]
            tv[whole] = np.abs(np.diff(uw, axis=1)).sum(axis=1) / (t[T - 1] - t[0])
        for q in np.flatnonzero(whole) if _resolved(t, T) else ():
            hf[q] = hf_share(t, u[q])
    for q in np.flatnonzero(~whole):
        ok = np.isfinite(u[q]).all(axis=1)
        n = T if ok.all() else int(np.argmin(ok))  # a divergence ends the record
        if n < 2:
            continue
        uq, tq = u[q, :n], t[:n]
        if not given:
            tv[q] = np.abs(np.diff(uq, axis=0)).sum(axis=0) / (tq[-1] - tq[0])
        hf[q] = hf_share(tq, uq)
    return {"iadu_per_s": tv.sum(axis=1), "iadu_per_s_per_input": tv, "hf_share": hf}


def _resolved(t, T: int, cutoff: float = HF_CUTOFF) -> bool:
    """Whether :func:`hf_share` can be other than NaN on the whole grid t (T samples): at
    least 4 samples and a rate above twice the cutoff (a campaign's 10 ms record is not:
    then the per-run loop is skipped)."""
    return T >= 4 and 1.0 / ((t[-1] - t[0]) / (T - 1)) > 2 * cutoff
