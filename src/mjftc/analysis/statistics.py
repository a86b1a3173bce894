"""Statistics of Monte Carlo campaigns: sample statistics, percentile bands, and what the
chain and the linear error dynamics predict (the references a campaign is checked against).

Statistics (``summary.json``): mean, sample standard deviation (ddof = 1), 5/50/95
percentiles, and the 95 % confidence interval of the mean by the normal approximation,
mean +- 1.96 std / sqrt(n), over the runs where the value is finite (``n`` is reported; a
diverged run has NaN samples after its divergence and NaN integrals). Memory stays flat in
the number of runs: chunks are streamed, percentile bands over time are computed one time
block at a time.
"""

from __future__ import annotations

import math

import numpy as np

from .nan_reductions import nanpercentile

__all__ = ["describe", "transient_occupancy", "exact_error_moment", "Z95", "binomial_upper95"]

#: two-sided 95 % quantile of the standard normal distribution
Z95 = 1.959963984540054

#: from this many runs on, the percentile bands come from :mod:`.order_stats` (below, its
#: gain is smaller than the cost of loading its compiled kernel)
BANDS_MIN_RUNS = 1000


def describe(v: np.ndarray) -> dict:
    """mean, std, 5/50/95 percentiles and the normal-approximation 95 % CI of the mean."""
    v = np.asarray(v, float)
    f = v[np.isfinite(v)]
    n = int(f.size)
    if n == 0:
        return {"n": 0, "mean": None, "std": None, "p5": None, "p50": None, "p95": None,
                "ci95": None}
    mean = float(np.mean(f))
    std = float(np.std(f, ddof=1)) if n > 1 else 0.0
    half = Z95 * std / math.sqrt(n)
    p5, p50, p95 = (float(x) for x in np.percentile(f, [5, 50, 95]))
    return {"n": n, "mean": mean, "std": std, "p5": p5, "p50": p50, "p95": p95,
            "ci95": [mean - half, mean + half]}


def _percentile_bands(a: np.ndarray, overwrite: bool = False, axis: int = 0) -> np.ndarray:
    """(times, 3): the 5/50/95 % percentiles over runs (axis 0, or ``axis`` 1 for an array
    of (times, runs)) of the non-NaN values (NaN where every value is NaN).

    For a float64 array of at least :data:`BANDS_MIN_RUNS` runs, from :mod:`.order_stats`:
    numpy's numbers bit for bit, several times faster (docs/PERFORMANCE.md), ``a`` left as
    it is (that module imports numba: only when it is used). Otherwise numpy's: one
    vectorised partition when every value is finite, numpy's per-row nanpercentile
    otherwise (a diverged run is NaN after its divergence); both interpolate linearly, so
    they agree wherever both apply. ``overwrite``: the caller no longer needs ``a``, which
    numpy may partition in place (the same order statistics, so the same bits; no copy of
    the block: 0.56 -> 0.2 s for three series of 10^4 runs x 599 times, measured).
    """
    if (isinstance(a, np.ndarray) and a.ndim == 2 and a.dtype == np.float64 and a.size
            and axis in (0, 1) and a.shape[axis] >= BANDS_MIN_RUNS):
        from .order_stats import percentile_bands

        return percentile_bands(a, axis)
    if np.isfinite(a).all():
        return np.percentile(a, [5, 50, 95], axis=axis, overwrite_input=overwrite).T
    with np.errstate(invalid="ignore"):  # all-NaN columns: NaN, quietly (nan_reductions)
        return nanpercentile(a, [5, 50, 95], axis=axis, overwrite_input=overwrite).T


def _p0(pb) -> np.ndarray:
    rz = pb.scenario.randomize
    gen = pb.system.generator
    if rz.initial_mode == "fixed":
        p = np.zeros(gen.n_modes)
        p[pb.initial_mode] = 1.0
        return p
    if rz.initial_mode == "stationary":
        return gen.stationary()
    p = np.asarray(rz.initial_mode, float)
    return p / p.sum()


def transient_occupancy(pb, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """P(r(t) = i) on ``t`` and the expected fraction of [0, T] spent in each mode.

    The fraction is (1/T) int_0^T p0^T expm(Pi s) ds, from one expm of the augmented matrix
    [[Pi, I], [0, 0]] (Van Loan).
    """
    import scipy.linalg

    Pi = pb.system.generator.Pi
    N = Pi.shape[0]
    p0 = _p0(pb)
    dt = t[1] - t[0] if t.size > 1 else 0.0
    E = scipy.linalg.expm(Pi * dt)
    pt = np.empty((t.size, N))
    p = p0.copy()
    for j in range(t.size):
        pt[j] = p
        p = p @ E
    T = pb.horizon
    Aug = np.zeros((2 * N, 2 * N))
    Aug[:N, :N] = Pi
    Aug[:N, N:] = np.eye(N)
    integral = p0 @ scipy.linalg.expm(Aug * T)[:N, N:]
    return pt, integral / T


def _is_linear(pb, t: np.ndarray) -> bool:
    """No known nonlinearity (f = 0) and a constant g on the record grid, nominal params."""
    if pb.per_run_signals:
        return False
    s = pb.signals
    f = s.evaluate("f", t, pb.param_values if len(pb.param_values) else None)
    g = s.evaluate("g", t, pb.param_values if len(pb.param_values) else None)
    return bool(np.all(f == 0.0) and np.all(g == g[:1]))


def exact_error_moment(pb, t: np.ndarray) -> np.ndarray:
    """E||e(t)||^2 of the continuous error dynamics e' = M_r e (g constant), via
    :func:`mjftc.design.certify.second_moments` (ImportError if it is not available)."""
    from ..design.certify import second_moments
    from ..estimation.adaptive import error_matrix

    sysm, g = pb.system, pb.gains
    Kg = np.einsum("ab,ibp->iap", g.Lambda, g.T)
    M = error_matrix(sysm.A, sysm.C, sysm.F, g.L, Kg, float(g.zeta))
    g0 = pb.signals.evaluate("g", [0.0], pb.param_values if len(pb.param_values) else None)[0]
    mu = np.concatenate([pb.x0 - pb.xhat0, g0 - pb.ghat0])
    S = np.outer(mu, mu)
    sp = pb.scenario.randomize.x0_spread
    if sp is not None:
        S[:sysm.n, :sysm.n] += np.diag(np.asarray(sp, float) ** 2 / 3.0)
    p0 = _p0(pb)
    X0 = p0[:, None, None] * S[None]
    X = second_moments(M, sysm.generator.Pi, X0, t)
    return np.trace(X, axis1=1, axis2=2)


def binomial_upper95(k: int, n: int) -> float | None:
    """One-sided 95 % Clopper-Pearson upper bound on a probability seen k times in n
    independent trials (the divergence probability of a campaign: 1 - 0.05^(1/n) for
    k = 0, the "rule of three" 3/n for large n); None for n = 0."""
    if n <= 0:
        return None
    if k >= n:
        return 1.0
    import scipy.stats

    return float(scipy.stats.beta.ppf(0.95, k + 1, n - k))
