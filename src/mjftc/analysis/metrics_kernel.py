"""The metrics of :func:`mjftc.analysis.metrics.batch_metrics` in one compiled pass over a
kernel's record, for campaigns: the same numbers, bit for bit (tested against
batch_metrics on the paper, diverged runs, flight and rotor records).

batch_metrics builds them from numpy expressions: some forty passes over the (runs, time,
component) record of a chunk, each making a (runs, time) temporary; 40 ms for a chunk of
256 runs of the paper, about a sixth of a campaign's CPU (measured). Here one loop over the
record in its memory order (time, component, run; the runs innermost, as the kernel writes
them) accumulates every metric at once.

Why the bits are the same: every element-wise step is the IEEE operation numpy does (the
differences, squares, the norm's sum over components in component order, sqrt, abs,
the comparisons), and every sum over time is taken sample after sample from the first,
which is how numpy reduces the time axis of these arrays: its runs are innermost in memory
(a record view, and numpy keeps that order in the temporaries and the boolean-indexed
window), so numpy adds one time row after another into the output (checked by the tests
for every metric). Means divide by the count as a float; a NaN (a diverged run's tail) is
left out of its sum and its count, as nanmean does (and numpy's plain mean when there is
none gives the same quotient). Nothing is compiled with fastmath (no reassociation, no
fused multiply-add).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["applies", "kernel_batch_metrics"]


@njit(inline="always", error_model="numpy")
def _square(y2, late, q, acc, cnt, acc_late, cnt_late):  # pragma: no cover - compiled
    """A squared sample into run q's sum and count, and into those of the late window when
    the sample is in it; a NaN adds 0.0 and is not counted (branch-free selects)."""
    ok = y2 == y2
    acc[q] += y2 if ok else 0.0
    cnt[q] += 1 if ok else 0
    okl = ok & late
    acc_late[q] += y2 if okl else 0.0
    cnt_late[q] += 1 if okl else 0


@njit(cache=True, nogil=True, error_model="numpy")
def _record_metrics(x, xh, g, gh, u, t, ref, xd, band, late, k,
                    settle, final, zrms, zpeak, zaxis, ex, exrms, exlate, egn, egrms,
                    eglate, egch, egchlate, gch, gchlate, urms, upeak, tv):  # pragma: no cover
    """One pass over the record x, xh (T, n, R), g, gh (T, r, R), u (T, m, R); the outputs
    (per component first, runs last) are overwritten. See the module docstring."""
    T, n, R = x.shape
    r = g.shape[1]
    m = u.shape[1]
    nlate = 0
    for j in range(T):
        nlate += 1 if late[j] else 0
    # per-run counters
    nvalid = np.zeros((n, R), np.int64)  # finite samples per state
    lastout = np.full((n, R), -1, np.int64)  # last sample outside the band
    c_z = np.zeros(R, np.int64)
    c_za = np.zeros((k, R), np.int64)
    c_ex = np.zeros(R, np.int64)
    c_exl = np.zeros(R, np.int64)
    c_eg = np.zeros(R, np.int64)
    c_egl = np.zeros(R, np.int64)
    c_ec = np.zeros((r, R), np.int64)
    c_ecl = np.zeros((r, R), np.int64)
    c_g = np.zeros((r, R), np.int64)
    c_gl = np.zeros((r, R), np.int64)
    c_u = np.zeros((m, R), np.int64)
    nz = np.zeros(R, np.int64)  # samples of zn that are not NaN (for its max)
    nu = np.zeros((m, R), np.int64)
    upto = np.full(R, T, np.int64)  # the first sample at which some u is not finite
    for a in (zrms, exrms, exlate, egrms, eglate):
        a[:] = 0.0
    for a2 in (zaxis, egch, egchlate, gch, gchlate, urms, tv):
        a2[:, :] = 0.0
    # maxima from -inf (every value is >= 0; a run without one is NaN below); a NaN never
    # compares greater, so it is left out as nanmax leaves it out
    zpeak[:] = -np.inf
    upeak[:, :] = -np.inf
    s = np.empty(R)
    # (the loops below are branch-free selects, so that the compiler vectorises them over
    # the runs: an element that is NaN adds 0.0, which leaves a sum of squares unchanged,
    # and is not counted)
    for j in range(T):
        lt = late[j]
        # settling: |x - ref| > band at a finite sample; the final value (below)
        for i in range(n):
            ri = ref[i]
            for q in range(R):
                v = x[j, i, q]
                fin = math.isfinite(v)
                nvalid[i, q] += 1 if fin else 0
                lastout[i, q] = j if (fin & (abs(v - ri) > band)) else lastout[i, q]
        # tracking error z1 = x[:k] - xd: its norm and each axis
        for i in range(k):
            xdi = xd[i]
            for q in range(R):
                d = x[j, i, q] - xdi
                y2 = d * d
                s[q] = y2 if i == 0 else s[q] + y2
                ok = y2 == y2
                zaxis[i, q] += y2 if ok else 0.0
                c_za[i, q] += 1 if ok else 0
        for q in range(R):
            zn = math.sqrt(s[q])
            y2 = zn * zn
            ok = y2 == y2
            zrms[q] += y2 if ok else 0.0
            c_z[q] += 1 if ok else 0
            zpeak[q] = zn if zn > zpeak[q] else zpeak[q]
            nz[q] += 1 if ok else 0
        # state estimation error ||x - xhat||
        for i in range(n):
            for q in range(R):
                d = x[j, i, q] - xh[j, i, q]
                s[q] = d * d if i == 0 else s[q] + d * d
        for q in range(R):
            e = math.sqrt(s[q])
            ex[j, q] = e
            _square(e * e, lt, q, exrms, c_ex, exlate, c_exl)
        # fault estimation error g - ghat, its norm; the fault itself
        for i in range(r):
            a_ec, n_ec, a_ecl, n_ecl = egch[i], c_ec[i], egchlate[i], c_ecl[i]
            a_g, n_g, a_gl, n_gl = gch[i], c_g[i], gchlate[i], c_gl[i]
            for q in range(R):
                d = g[j, i, q] - gh[j, i, q]
                y2 = d * d
                s[q] = y2 if i == 0 else s[q] + y2
                _square(y2, lt, q, a_ec, n_ec, a_ecl, n_ecl)
                gv = g[j, i, q]
                _square(gv * gv, lt, q, a_g, n_g, a_gl, n_gl)
        for q in range(R):
            e = math.sqrt(s[q])
            egn[j, q] = e
            _square(e * e, lt, q, egrms, c_eg, eglate, c_egl)
        # the input: RMS, peak |u|, and its total variation up to the first non-finite
        # sample (chattering)
        for q in range(R):
            allfin = True
            for i in range(m):
                allfin = allfin & math.isfinite(u[j, i, q])
            upto[q] = j if ((not allfin) & (upto[q] == T)) else upto[q]
        for i in range(m):
            for q in range(R):
                v = u[j, i, q]
                y2 = v * v
                ok = y2 == y2
                urms[i, q] += y2 if ok else 0.0
                c_u[i, q] += 1 if ok else 0
                av = abs(v)
                upeak[i, q] = av if av > upeak[i, q] else upeak[i, q]
                nu[i, q] += 1 if av == av else 0
                dv = abs(v - u[j - 1, i, q]) if j > 0 else 0.0
                tv[i, q] += dv if ((j > 0) & (j < upto[q])) else 0.0
    # the means: sum / count (NaN where nothing counted), then sqrt
    for q in range(R):
        zrms[q] = math.sqrt(zrms[q] / c_z[q])
        exrms[q] = math.sqrt(exrms[q] / c_ex[q])
        exlate[q] = math.sqrt(exlate[q] / c_exl[q])
        egrms[q] = math.sqrt(egrms[q] / c_eg[q])
        eglate[q] = math.sqrt(eglate[q] / c_egl[q])
        if nz[q] == 0:
            zpeak[q] = np.nan
        for i in range(k):
            zaxis[i, q] = math.sqrt(zaxis[i, q] / c_za[i, q])
        for i in range(r):
            egch[i, q] = math.sqrt(egch[i, q] / c_ec[i, q])
            egchlate[i, q] = math.sqrt(egchlate[i, q] / c_ecl[i, q])
            gch[i, q] = math.sqrt(gch[i, q] / c_g[i, q])
            gchlate[i, q] = math.sqrt(gchlate[i, q] / c_gl[i, q])
        for i in range(m):
            urms[i, q] = math.sqrt(urms[i, q] / c_u[i, q])
            if nu[i, q] == 0:
                upeak[i, q] = np.nan
        # total variation per second over the finite part of the record (>= 2 samples)
        nn = upto[q]
        for i in range(m):
            tv[i, q] = tv[i, q] / (t[nn - 1] - t[0]) if nn >= 2 else np.nan
        # settling time: the sample after the last one outside the band, if that sample
        # is among the finite ones; the final value: at the last finite sample of state 0
        last = max(nvalid[0, q] - 1, 0)
        for i in range(n):
            kk = lastout[i, q] + 1
            ok = nvalid[i, q] > 0 and kk < nvalid[i, q]
            settle[i, q] = t[min(kk, T - 1)] if ok else np.nan
            final[i, q] = x[last, i, q] if nvalid[0, q] > 0 else np.nan


def applies(res) -> bool:
    """Whether ``res`` holds the kernel's record: x, xhat, g, ghat and u (runs, time, c)
    views of (time, c, runs) C-ordered float64 arrays. numpy sums their time axis sample
    after sample, which is what :func:`_record_metrics` does; a record of another layout
    (the numpy reference loop's, the rotor vehicle's x) numpy sums pairwise, so
    :func:`mjftc.analysis.metrics.batch_metrics` measures it."""
    return all(a.ndim == 3 and a.dtype == np.float64 and a.transpose(1, 2, 0).flags.c_contiguous
               for a in (res.x, res.xhat, res.g, res.ghat, res.u))


def kernel_batch_metrics(res, keep: dict | None = None) -> dict:
    """:func:`mjftc.analysis.metrics.batch_metrics` of ``res`` (the same dictionary, the
    same bits), computed by :func:`_record_metrics`; ``res`` must hold the kernel's record
    (:func:`applies`)."""
    from .chattering import chattering_metrics

    if not applies(res):
        raise ValueError("kernel_batch_metrics: not a kernel record (see applies)")
    pb = res.problem
    sysm = pb.system
    t = np.ascontiguousarray(res.t, float)
    x, xh, g, gh, u = (a.transpose(1, 2, 0) for a in (res.x, res.xhat, res.g, res.ghat, res.u))
    T, n, R = x.shape
    r, m = g.shape[1], u.shape[1]
    k = pb.second_order.k
    ref = np.concatenate([pb.xd, np.zeros(sysm.n - k)]).astype(float)
    band = float(pb.scenario.simulation.settle_band)
    late = np.ascontiguousarray(res.t >= 0.3 * pb.horizon)
    e = np.empty
    settle, final = e((n, R)), e((n, R))
    zrms, zpeak, zaxis = e(R), e(R), e((k, R))
    ex, exrms, exlate = e((T, R)), e(R), e(R)
    egn, egrms, eglate = e((T, R)), e(R), e(R)
    egch, egchlate, gch, gchlate = e((r, R)), e((r, R)), e((r, R)), e((r, R))
    urms, upeak, tv = e((m, R)), e((m, R)), e((m, R))
    _record_metrics(x, xh, g, gh, u, t, ref, np.ascontiguousarray(pb.xd, float), band, late,
                    k, settle, final, zrms, zpeak, zaxis, ex, exrms, exlate, egn, egrms,
                    eglate, egch, egchlate, gch, gchlate, urms, upeak, tv)
    if keep is not None:
        # (runs, time) views, runs innermost in memory, as batch_metrics's norms are
        keep.update(state_error_norm=ex.T, fault_error_norm=egn.T)
    states = {name: {"settling_time": settle[i], "final": final[i]}
              for i, name in enumerate(sysm.state_names)}
    return {
        "states": states,
        "tracking_error": {"rms": zrms, "peak": zpeak, "rms_per_axis": zaxis.T},
        "state_estimation_error": {"rms": exrms, "rms_last70": exlate},
        "fault_estimation_error": {
            "rms": egrms, "rms_last70": eglate,
            "rms_per_channel": egch.T, "rms_last70_per_channel": egchlate.T,
            "fault_rms_per_channel": gch.T, "fault_rms_last70_per_channel": gchlate.T,
        },
        "control": {"rms": urms.T, "peak": upeak.T},
        "chattering": chattering_metrics(res.t, res.u, tv=tv.T),
    }

