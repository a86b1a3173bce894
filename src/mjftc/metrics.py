"""Metrics of one run (``metrics.json``) and the signal functions they are built from.

Definitions (all on the recorded uniform grid; NaN samples after a divergence are ignored):

- settling time of a signal to a reference within a band: the first recorded time after
  which |signal - reference| <= band holds to the end of the record; ``None`` when it never
  does. Angles settle to the set-point x_d, rates to 0; the band is
  ``simulation.settle_band`` in the state's unit.
- RMS over a window: sqrt of the mean of the squared samples in the window.
- tracking error: z1 = x1 - x_d, its Euclidean norm over the axes at each sample.
- estimation errors: ||x - xhat|| and ||g - ghat|| per sample (and per component).
- "last 70 %": the window [0.3 T, T] of the horizon T.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["settling_time", "rms", "run_metrics", "overshoot", "iae", "ise",
           "total_variation", "response_time"]


def settling_time(t, y, ref=0.0, band=0.02):
    """First time after which |y - ref| <= band to the end; None if never (or no data)."""
    t = np.asarray(t, float)
    err = np.abs(np.asarray(y, float) - ref)
    ok = np.isfinite(err)
    if not ok.any():
        return None
    t, err = t[ok], err[ok]
    outside = np.flatnonzero(err > band)
    if outside.size == 0:
        return float(t[0])
    k = outside[-1] + 1
    return float(t[k]) if k < t.size else None


def rms(y, axis=0):
    """Root mean square, ignoring NaN."""
    import warnings

    y = np.asarray(y, float)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN window -> NaN, reported as null
        return np.sqrt(np.nanmean(y**2, axis=axis))


def overshoot(y, ref=0.0, y0=None):
    """Largest excursion beyond ``ref`` on the far side from the start, as a fraction of
    |y0 - ref| (0 when the signal never crosses the reference)."""
    y = np.asarray(y, float)
    y0 = y[0] if y0 is None else y0
    d0 = y0 - ref
    if d0 == 0:
        return 0.0
    beyond = -(y - ref) * np.sign(d0)
    return float(max(0.0, np.nanmax(beyond)) / abs(d0))


def iae(t, e):
    """Integral of |e| dt (trapezoid rule)."""
    return float(np.trapezoid(np.abs(e), t))


def ise(t, e):
    """Integral of e^2 dt (trapezoid rule)."""
    return float(np.trapezoid(np.asarray(e) ** 2, t))


def total_variation(u):
    """Sum of |u[k+1] - u[k]| (per column for 2-D input)."""
    u = np.asarray(u, float)
    return np.nansum(np.abs(np.diff(u, axis=0)), axis=0)


def response_time(t, err, amplitude, t_onset, fraction=0.1):
    """Time after ``t_onset`` for |err| to enter and stay within ``fraction * amplitude``.

    Returns None when it never does. Used for the estimation response after a fault onset.
    """
    t = np.asarray(t, float)
    sel = t >= t_onset
    st = settling_time(t[sel], np.abs(np.asarray(err, float)[sel]), 0.0, fraction * amplitude)
    return None if st is None else st - t_onset


def _clean(v):
    if isinstance(v, (np.floating, float)):
        return None if not math.isfinite(float(v)) else float(v)
    if isinstance(v, np.ndarray):
        return [_clean(x) for x in v.tolist()]
    if isinstance(v, list):
        return [_clean(x) for x in v]
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    return v


def run_metrics(res, q: int = 0) -> dict:
    """The ``metrics.json`` dictionary of run ``q`` of a :class:`~mjftc.sim.result.SimResult`."""
    pb = res.problem
    sysm = pb.system
    sc = pb.scenario
    t = res.t
    x, xh, g, gh, u = res.x[q], res.xhat[q], res.g[q], res.ghat[q], res.u[q]
    k = pb.second_order.k
    ref = np.concatenate([pb.control.xd, np.zeros(sysm.n - k)])
    band = sc.simulation.settle_band
    states = {}
    for i, name in enumerate(sysm.state_names):
        valid = np.flatnonzero(np.isfinite(x[:, i]))
        states[name] = {
            "settling_time": settling_time(t, x[:, i], ref[i], band),
            "final": float(x[valid[-1], i]) if valid.size else None,
            "unit": sysm.state_units[i],
        }
    z1 = x[:, :k] - pb.control.xd
    zn = np.linalg.norm(z1, axis=1)
    late = t >= 0.3 * pb.horizon
    ex = np.linalg.norm(x - xh, axis=1)
    eg = g - gh
    egn = np.linalg.norm(eg, axis=1)
    path = res.paths[q]
    occ = path.occupation(sysm.n_modes)
    out = {
        "scenario": sc.name,
        "seed": res.seed,
        "run": int(res.runs[q]),
        "horizon": pb.horizon,
        "control_rate": sc.simulation.control_rate,
        "diverged": bool(res.diverged[q]),
        "divergence": res.divergence_message(q) if res.diverged[q] else None,
        "settle_band": band,
        "states": states,
        "tracking_error": {
            "rms": rms(zn), "peak": float(np.nanmax(zn)),
            "rms_per_axis": dict(zip(sysm.state_names[:k], rms(z1).tolist(), strict=True)),
        },
        "state_estimation_error": {"rms": rms(ex), "rms_last70": rms(ex[late])},
        "fault_estimation_error": {
            "rms": rms(egn), "rms_last70": rms(egn[late]),
            "rms_per_channel": rms(eg).tolist(), "rms_last70_per_channel": rms(eg[late]).tolist(),
            "fault_rms_per_channel": rms(g).tolist(),
            "fault_rms_last70_per_channel": rms(g[late]).tolist(),
        },
        "control": {"rms": rms(u).tolist(), "peak": np.nanmax(np.abs(u), axis=0).tolist()},
        "modes": {
            "switches": path.n_switches,
            "time_in_mode": {str(i + 1): float(occ[i]) for i in range(sysm.n_modes)},
        },
    }
    return _clean(out)
