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
- chattering of u (IADU per second, the share of energy above 50 Hz):
  :mod:`mjftc.analysis.chattering`.
"""

from __future__ import annotations

import math

import numpy as np

from .chattering import chattering_metrics
from .nan_reductions import nanmax, nanmean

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
    """Root mean square, ignoring NaN (NaN for an all-NaN window, reported as null)."""
    y = np.asarray(y, float)
    y2 = y * y
    if not np.isnan(y2).any():  # the common case: no diverged run, plain (faster) mean
        return np.sqrt(np.mean(y2, axis=axis))
    return np.sqrt(nanmean(y2, axis=axis))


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
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.ndarray):
        return [_clean(x) for x in v.tolist()]
    if isinstance(v, list):
        return [_clean(x) for x in v]
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    return v


def settling_times(t, y, ref, band) -> np.ndarray:
    """:func:`settling_time` for every row of ``y`` (runs, time) at once; NaN for never.

    NaN samples (after a divergence) end a row's record.
    """
    y = np.asarray(y, float)
    valid = np.isfinite(y)
    outside = (np.abs(y - ref) > band) & valid
    T = y.shape[1]
    nvalid = valid.sum(axis=1)
    any_out = outside.any(axis=1)
    last_out = T - 1 - np.argmax(outside[:, ::-1], axis=1)
    k = np.where(any_out, last_out + 1, 0)
    ok = (nvalid > 0) & (k < nvalid)
    return np.where(ok, np.asarray(t)[np.minimum(k, T - 1)], np.nan)


def _norm(a, b=None) -> np.ndarray:
    """Euclidean norm over the last axis of (runs, time, c), of ``a - b`` when ``b`` is
    given (component by component: no (runs, time, c) difference is formed), summing the
    components in order; elementwise on (runs, time) slices, which is fast for the engine's
    layout (runs innermost in memory), where np.linalg.norm's reduction over the last axis
    is not."""
    def comp(i):
        return a[..., i] if b is None else a[..., i] - b[..., i]

    d = comp(0)
    s = d * d
    for i in range(1, a.shape[-1]):
        d = comp(i)
        s += d * d
    return np.sqrt(s)


def _nanmax(a, axis):
    if not np.isnan(a).any():
        return np.max(a, axis=axis)
    return nanmax(a, axis=axis)


def batch_metrics(res, keep: dict | None = None) -> dict:
    """The metrics of ``metrics.json`` for all runs at once: leaves are arrays over runs,
    (R,) for a number and (R, c) for a per-component list. See the module docstring.

    ``keep``, if given, receives the (runs, time) error norms ``state_error_norm``
    ||x - xhat|| and ``fault_error_norm`` ||g - ghat|| (campaigns store them)."""
    pb = res.problem
    sysm = pb.system
    t = res.t
    x, xh, g, gh, u = res.x, res.xhat, res.g, res.ghat, res.u
    R = x.shape[0]
    k = pb.second_order.k
    ref = np.concatenate([pb.xd, np.zeros(sysm.n - k)])
    band = pb.scenario.simulation.settle_band
    valid = np.isfinite(x[:, :, 0])
    last = np.maximum(valid.sum(axis=1) - 1, 0)
    states = {}
    for i, name in enumerate(sysm.state_names):
        fin = x[np.arange(R), last, i]
        states[name] = {"settling_time": settling_times(t, x[:, :, i], ref[i], band),
                        "final": np.where(valid.any(axis=1), fin, np.nan)}
    z1 = x[:, :, :k] - pb.xd
    zn = _norm(z1)
    late = t >= 0.3 * pb.horizon
    ex = _norm(x, xh)
    eg = g - gh
    egn = _norm(eg)
    if keep is not None:
        keep.update(state_error_norm=ex, fault_error_norm=egn)
    return {
        "states": states,
        "tracking_error": {"rms": rms(zn, axis=1), "peak": _nanmax(zn, axis=1),
                           "rms_per_axis": rms(z1, axis=1)},
        "state_estimation_error": {"rms": rms(ex, axis=1), "rms_last70": rms(ex[:, late], axis=1)},
        "fault_estimation_error": {
            "rms": rms(egn, axis=1), "rms_last70": rms(egn[:, late], axis=1),
            "rms_per_channel": rms(eg, axis=1), "rms_last70_per_channel": rms(eg[:, late], axis=1),
            "fault_rms_per_channel": rms(g, axis=1),
            "fault_rms_last70_per_channel": rms(g[:, late], axis=1),
        },
        "control": {"rms": rms(u, axis=1), "peak": _nanmax(np.abs(u), axis=1)},
        "chattering": chattering_metrics(t, u),  # analysis/chattering.py
    }


def _pick(d, q):
    return {k: _pick(v, q) if isinstance(v, dict) else v[q] for k, v in d.items()}


def run_metrics(res, q: int = 0, batch: dict | None = None) -> dict:
    """The ``metrics.json`` dictionary of run ``q`` of a :class:`~mjftc.sim.result.SimResult`.

    ``batch`` (from :func:`batch_metrics`) avoids recomputing when called for many runs.
    """
    pb = res.problem
    sysm = pb.system
    sc = pb.scenario
    b = _pick(batch if batch is not None else batch_metrics(res), q)
    for i, name in enumerate(sysm.state_names):
        b["states"][name]["unit"] = sysm.state_units[i]
    k = pb.second_order.k
    b["tracking_error"]["rms_per_axis"] = dict(zip(
        sysm.state_names[:k], np.asarray(b["tracking_error"]["rms_per_axis"]).tolist(),
        strict=True))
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
        "settle_band": sc.simulation.settle_band,
        **b,
        "modes": {
            "switches": path.n_switches,
            "time_in_mode": {str(i + 1): float(occ[i]) for i in range(sysm.n_modes)},
        },
    }
    return _clean(out)
