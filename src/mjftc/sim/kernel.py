"""The compiled closed-loop kernel: plant, observer and controller over a batch of runs.

Layout: every array that varies per run has the run index last (``x[i, q]``), and every hot
loop runs over the lanes of a block innermost (``for i: for j: for q``) with per-lane
accumulators, so LLVM vectorises across runs. Blocks of ``LANES`` runs go to threads with
``prange``. The fractional powers of the sliding-mode laws use :func:`_vlog` / :func:`_vexp`,
written in plain IEEE arithmetic on lane arrays (bit-level range reduction through int64
views, then polynomials; about 1e-16 relative error), because calls to the C library's
``exp``/``log`` cannot be vectorised here (no SVML). No fast-math flags: a lane computes the
same bits whether it runs in a vector register or in a scalar remainder, so a run's
trajectory does not depend on the block size, the chunking or the thread count.

One control interval [t_k, t_k + Ts] (the flight computer's cycle):

1. sample e_y = y_k - C_i xhat_k = C_i (x(t_k) - xhat_k) (mode i = r(t_k) is known);
2. control u_k from (xhat_k, ghat_k) by the law of :mod:`mjftc.control.laws`, held (ZOH)
   (ghat_k = eta_k + zeta K_i e_y,k, the FAFE law (28) in integrated form);
3. observer (26) with (28), state z = [xhat; eta]: exact model propagation with u + f and
   the innovation held (see :mod:`mjftc.estimation.adaptive`):
   z_{k+1} = Phi_i z_k + Gu_i (u_k + f_k) + Ge_i e_y,k;
4. plant (17) by RK4, ``S`` steps per segment, the interval split at each mode switch so the
   plant switches at the exact sampled instant.

The known f used by controller and observer is its Simpson average over the coming interval.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba import prange

from ..model.signals import STACK, eval_program

LANES = 64

# controller laws (names in mjftc.control.laws.LAWS)
LAW_NFTSM, LAW_NTSM, LAW_SMC, LAW_PD = 0, 1, 2, 3

_opts = dict(cache=True, error_model="numpy", nogil=True)

_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10
_INV_LN2 = 1.44269504088896338700e00
_SQRT2 = 1.4142135623730951
_ROUND = 6755399441055744.0  # 1.5 * 2^52: x + _ROUND rounds x to an integer in the low bits
_TINY = 1e-300


@numba.njit(inline="always", **_opts)
def _vlog(x, out, nl, mf, mi):
    """out[q] = log(x[q]) for normal x[q] > 0, vectorisable (mf/mi: float/int64 views)."""
    for q in range(nl):
        mf[q] = x[q]
    for q in range(nl):
        b = mi[q]
        e = ((b >> 52) & 0x7FF) - 1023
        mi[q] = (b & 0xFFFFFFFFFFFFF) | 0x3FF0000000000000
        out[q] = float(e)
    for q in range(nl):
        m = mf[q]  # in [1, 2)
        e = out[q]
        big = m > _SQRT2
        m = m * 0.5 if big else m
        e = e + 1.0 if big else e
        s = (m - 1.0) / (m + 1.0)  # |s| <= 0.1716
        s2 = s * s
        p = 1.0 / 21.0
        p = p * s2 + 1.0 / 19.0
        p = p * s2 + 1.0 / 17.0
        p = p * s2 + 1.0 / 15.0
        p = p * s2 + 1.0 / 13.0
        p = p * s2 + 1.0 / 11.0
        p = p * s2 + 1.0 / 9.0
        p = p * s2 + 1.0 / 7.0
        p = p * s2 + 1.0 / 5.0
        p = p * s2 + 1.0 / 3.0
        p = p * s2 + 1.0
        out[q] = e * _LN2_HI + (2.0 * s * p + e * _LN2_LO)


@numba.njit(inline="always", **_opts)
def _vexp(x, out, nl, mf, mi):
    """out[q] = exp(x[q]) for x in [-708, 709] (clamped), vectorisable."""
    for q in range(nl):
        v = min(709.0, max(-708.0, x[q]))
        t = v * _INV_LN2 + _ROUND
        mf[q] = t
        k = t - _ROUND  # round(v / ln 2), exactly an integer
        r = (v - k * _LN2_HI) - k * _LN2_LO  # |r| <= 0.347
        p = 1.0 / 6227020800.0
        p = p * r + 1.0 / 479001600.0
        p = p * r + 1.0 / 39916800.0
        p = p * r + 1.0 / 3628800.0
        p = p * r + 1.0 / 362880.0
        p = p * r + 1.0 / 40320.0
        p = p * r + 1.0 / 5040.0
        p = p * r + 1.0 / 720.0
        p = p * r + 1.0 / 120.0
        p = p * r + 1.0 / 24.0
        p = p * r + 1.0 / 6.0
        p = p * r + 0.5
        p = p * r + 1.0
        p = p * r + 1.0
        out[q] = p
    for q in range(nl):
        mi[q] = (mi[q] + 1023) << 52  # 2^k from the integer in the low bits
    for q in range(nl):
        out[q] = out[q] * mf[q]


@numba.njit(**_opts)
def _vpow(X, cf, P, nl, mf, mi, tmp):
    """P[c, a, q] = X[c, a, q] ** cf[c] for X > 0 (all powers of a control step in one call)."""
    for c in range(X.shape[0]):
        for a in range(X.shape[1]):
            _vlog(X[c, a], tmp, nl, mf, mi)
            for q in range(nl):
                tmp[q] = cf[c] * tmp[q]
            _vexp(tmp, P[c, a], nl, mf, mi)


@numba.njit(inline="always", **_opts)
def _madd(acc, kind, M, Ml, i, j, v, jv, nl):
    """acc[q] += M_{mode(q)}[i, j] * v[jv, q]: nothing for a structural zero (kind 0), one
    broadcast value for an entry equal in every mode (1), the lane-major copy otherwise (2).
    Skipping an exact zero and broadcasting an equal value leave every sum bit-identical."""
    if kind == 1:
        c = M[0, i, j]
        for q in range(nl):
            acc[q] += c * v[jv, q]
    elif kind == 2:
        for q in range(nl):
            acc[q] += Ml[i, j, q] * v[jv, q]


@numba.njit(inline="always", **_opts)
def _maddc(acc, kind, M, Ml, i, j, c, nl):
    """acc[q] += M_{mode(q)}[i, j] * c for a scalar c (kinds as in _madd)."""
    if kind == 1:
        v = M[0, i, j] * c
        for q in range(nl):
            acc[q] += v
    elif kind == 2:
        for q in range(nl):
            acc[q] += Ml[i, j, q] * c


@numba.njit(inline="always", **_opts)
def _advance(q, tnow, mode, ptr, path_t, path_m, end):
    """Take every switch of lane q at or before tnow."""
    while ptr[q] < end and path_t[ptr[q]] <= tnow:
        mode[q] = path_m[ptr[q]]
        ptr[q] += 1


@numba.njit(**_opts)
def _load_lane(q, md, A, B, F, C, K, Phi, Gu, Ge, A21, A22, F2, B2pinv,
               Al, Bl, Fl, Cl, Kl, Phl, Gul, Gel, A21l, A22l, F2l, B2l):
    """Copy mode md's matrices into lane q of the lane-major copies."""
    for i in range(A.shape[1]):
        for j in range(A.shape[2]):
            Al[i, j, q] = A[md, i, j]
        for j in range(B.shape[2]):
            Bl[i, j, q] = B[md, i, j]
        for j in range(F.shape[2]):
            Fl[i, j, q] = F[md, i, j]
    for i in range(C.shape[1]):
        for j in range(C.shape[2]):
            Cl[i, j, q] = C[md, i, j]
    for i in range(K.shape[1]):
        for j in range(K.shape[2]):
            Kl[i, j, q] = K[md, i, j]
    for i in range(Phi.shape[1]):
        for j in range(Phi.shape[2]):
            Phl[i, j, q] = Phi[md, i, j]
        for j in range(Gu.shape[2]):
            Gul[i, j, q] = Gu[md, i, j]
        for j in range(Ge.shape[2]):
            Gel[i, j, q] = Ge[md, i, j]
    for i in range(A21.shape[1]):
        for j in range(A21.shape[2]):
            A21l[i, j, q] = A21[md, i, j]
            A22l[i, j, q] = A22[md, i, j]
        for j in range(F2.shape[2]):
            F2l[i, j, q] = F2[md, i, j]
    for i in range(B2pinv.shape[1]):
        for j in range(B2pinv.shape[2]):
            B2l[i, j, q] = B2pinv[md, i, j]


@numba.njit(**_opts)
def _eval_signals(code, consts, starts, cstarts, first, last, t, params, out, j, stack):
    for c in range(first, last):
        out[j, c - first] = eval_program(code, consts, starts[c], starts[c + 1], cstarts[c], t,
                                         params, stack)


@numba.njit(parallel=True, **_opts)
def run_kernel(
    # plant (17)
    A, B, F, C,
    # observer (26), (28): z = [xhat; eta] discretised; K = Lambda T_i
    Phi, Gu, Ge, K, zeta,
    # controller, second-order form (29)
    law, A21, A22, B2pinv, F2, xd, k1inv, k2, k2inv, pq, gam, eps, chi, eta, phi, z2floor,
    c_smc, kp, kd,
    # signals: compiled programs, channel slices, per-run parameters (P, R), and, when no
    # signal depends on a per-run parameter, their table on the half-step grid j * Ts/(2S):
    # tab_g (2 S (K + 1) + 1, r), tab_f (2 S (K + 1) + 1, m)
    code, consts, starts, cstarts, g0, g1, f0, f1, params, per_run_signals, tab_g, tab_f,
    # mode paths, ragged: times/modes of run r are [off[r], off[r+1])
    path_t, path_m, path_off,
    # initial conditions (n, R), (n, R), (r, R): eta_0 = ghat_0 (e_y(0) term added at k = 0)
    x0, xhat0, ghat0,
    # time grid
    Ts, nsteps, S, rec_every, bound,
    # outputs, (nrec, R) and (nrec, dim, R); the engine hands out (R, nrec, dim) views
    o_mode, o_x, o_xhat, o_g, o_ghat, o_u, status, div_step, div_state,
    # kind of each matrix entry over the modes (int8): 0 zero in every mode, 1 the same value
    # in every mode, 2 varying (see _madd): A, B, F, C, K, Phi, Gu, Ge, A21, A22, F2, B2+
    kA, kB, kF, kC, kK, kPhi, kGu, kGe, kA21, kA22, kF2, kB2,
    # () for a batch; (0,) for a batch of exactly one run (see below)
    one_lane,
):
    n = A.shape[1]
    m = B.shape[2]
    r = F.shape[2]
    p = C.shape[1]
    kk = A21.shape[1]
    nz = n + r
    R = x0.shape[1]
    nblocks = (R + LANES - 1) // LANES
    nsig_g = g1 - g0
    nsig_f = f1 - f0
    forced = np.zeros(n, np.bool_)  # rows of B f + F g with some entry
    for i in range(n):
        for c in range(nsig_f):
            forced[i] |= kB[i, c] != 0
        for c in range(nsig_g):
            forced[i] |= kF[i, c] != 0
    for b in prange(nblocks):
        lo = b * LANES
        # The same code, compiled twice: for one_lane = (0,) the lane count is the constant 1,
        # so LLVM removes every lane loop's set-up, vector body and remainder (a single run
        # costs about half as much); for () it is the run-time block width. A lane computes
        # the same bits either way (tested: a run alone equals the same run in a batch).
        nl = 1 if len(one_lane) == 1 else min(LANES, R - lo)
        stack = np.empty(STACK)
        x = np.empty((n, nl))
        xh = np.empty((n, nl))
        gh = np.empty((r, nl))
        etah = np.empty((r, nl))
        ey = np.empty((p, nl))
        dx = np.empty((n, nl))
        uf = np.empty((m, nl))  # u + f, the observer's input
        u = np.empty((m, nl))
        fk = np.empty((m, nl))
        gk = np.empty((r, nl))
        acc = np.empty(nl)
        mode = np.empty(nl, np.int64)
        ptr = np.empty(nl, np.int64)
        nxt = np.empty(nl)  # time of the lane's next switch (inf: none)
        alive = np.ones(nl, np.bool_)
        okv = np.empty(nl, np.bool_)
        tc = np.empty(nl)
        te = np.empty(nl)
        h = np.empty(nl)
        # RK4 work
        kst = np.empty((4, n, nl))
        xs = np.empty((nz, nl))
        bu = np.empty((n, nl))  # B_i u, constant over the interval
        frc = np.empty((3, n, nl))  # forcing B (u + f) + F g at the stage times
        sg = np.empty((1, max(nsig_g, 1)))
        sf = np.empty((1, max(nsig_f, 1)))
        sf3 = np.empty((3, max(nsig_f, 1)))
        # control work (per lane)
        ades = np.empty((kk, nl))
        PX = np.empty((3, kk, nl))  # |z1|, |z2|, z2^2 + d^2 per axis
        PP = np.empty((3, kk, nl))  # their powers gamma, p/q, (1 - p/q)/2
        pcf = np.array([gam, pq, 0.5 * (1.0 - pq)])
        ptmp = np.empty(nl)
        z1a = np.empty((kk, nl))
        z1da = np.empty((kk, nl))
        z2a = np.empty((kk, nl))
        mf = np.empty(nl)
        mi = mf.view(np.int64)
        # lane-major copies of the mode-dependent matrices (refreshed when a lane switches):
        # unit-stride loads across lanes instead of gathers A[mode[q], i, j]
        lmode = np.full(nl, -1, np.int64)
        Al = np.empty((n, n, nl))
        Bl = np.empty((n, m, nl))
        Fl = np.empty((n, r, nl))
        Cl = np.empty((p, n, nl))
        Kl = np.empty((r, p, nl))
        Phl = np.empty((nz, nz, nl))
        Gul = np.empty((nz, m, nl))
        Gel = np.empty((nz, p, nl))
        A21l = np.empty((kk, kk, nl))
        A22l = np.empty((kk, kk, nl))
        F2l = np.empty((kk, r, nl))
        B2l = np.empty((m, kk, nl))
        for q in range(nl):
            rr = lo + q
            for i in range(n):
                x[i, q] = x0[i, rr]
                xh[i, q] = xhat0[i, rr]
            for i in range(r):
                etah[i, q] = ghat0[i, rr]
            mode[q] = path_m[path_off[rr]]
            ptr[q] = path_off[rr] + 1
            nxt[q] = path_t[ptr[q]] if ptr[q] < path_off[rr + 1] else math.inf
            status[rr] = 0
            div_step[rr] = -1
            div_state[rr] = -1
        rec = 0
        for k in range(nsteps + 1):
            t = k * Ts
            for q in range(nl):
                if lmode[q] != mode[q]:
                    _load_lane(q, mode[q], A, B, F, C, K, Phi, Gu, Ge, A21, A22, F2, B2pinv,
                               Al, Bl, Fl, Cl, Kl, Phl, Gul, Gel, A21l, A22l, F2l, B2l)
                    lmode[q] = mode[q]
            # ---- signals: g(t_k) for the record; f averaged over the coming interval
            if per_run_signals:
                for q in range(nl):
                    prm = params[:, lo + q]
                    _eval_signals(code, consts, starts, cstarts, g0, g1, t, prm, sg, 0, stack)
                    _eval_signals(code, consts, starts, cstarts, f0, f1, t, prm, sf3, 0, stack)
                    _eval_signals(code, consts, starts, cstarts, f0, f1, t + 0.5 * Ts, prm,
                                  sf3, 1, stack)
                    _eval_signals(code, consts, starts, cstarts, f0, f1, t + Ts, prm, sf3, 2,
                                  stack)
                    for c in range(nsig_g):
                        gk[c, q] = sg[0, c]
                    for c in range(nsig_f):
                        fk[c, q] = (sf3[0, c] + 4.0 * sf3[1, c] + sf3[2, c]) / 6.0
            else:
                base = 2 * S * k
                for c in range(nsig_g):
                    v = tab_g[base, c]
                    for q in range(nl):
                        gk[c, q] = v
                for c in range(nsig_f):
                    v = (tab_f[base, c] + 4.0 * tab_f[base + S, c]
                         + tab_f[base + 2 * S, c]) / 6.0
                    for q in range(nl):
                        fk[c, q] = v
            # ---- 1. measurement and output error
            for j in range(n):
                for q in range(nl):
                    dx[j, q] = x[j, q] - xh[j, q]
            for a in range(p):
                for q in range(nl):
                    acc[q] = 0.0
                for j in range(n):
                    _madd(acc, kC[a, j], C, Cl, a, j, dx, j, nl)
                for q in range(nl):
                    ey[a, q] = acc[q]
            # ghat_k = eta_k + zeta K_i e_y,k  (eq. (28) integrated; at k = 0 eta_0 is set so
            # that ghat_0 is the given initial value)
            for i in range(r):
                for q in range(nl):
                    acc[q] = 0.0
                for j in range(p):
                    _madd(acc, kK[i, j], K, Kl, i, j, ey, j, nl)
                if k == 0:
                    for q in range(nl):
                        etah[i, q] -= zeta * acc[q]
                for q in range(nl):
                    gh[i, q] = etah[i, q] + zeta * acc[q]
            # ---- 2. control law: desired acceleration per axis, then the input
            for a in range(kk):
                for q in range(nl):
                    z1a[a, q] = xh[a, q] - xd[a]
                    z1da[a, q] = xh[kk + a, q]  # x2 - xd', xd constant
                    z2a[a, q] = z1da[a, q] + chi * z1a[a, q]
            if law == LAW_NFTSM or law == LAW_NTSM:
                for a in range(kk):
                    for q in range(nl):
                        PX[0, a, q] = abs(z1a[a, q]) + _TINY
                        PX[1, a, q] = abs(z2a[a, q]) + _TINY
                        PX[2, a, q] = z2a[a, q] * z2a[a, q] + z2floor * z2floor
                _vpow(PX, pcf, PP, nl, mf, mi, ptmp)
            for a in range(kk):
                if law == LAW_PD:
                    for q in range(nl):
                        ades[a, q] = -kp * z1a[a, q] - kd * z1da[a, q]
                elif law == LAW_SMC:
                    for q in range(nl):
                        s = z1da[a, q] + c_smc * z1a[a, q]
                        ades[a, q] = (-c_smc * z1da[a, q] - eps * s
                                      - eta * min(1.0, max(-1.0, s / phi)))
                else:
                    ki = k1inv[a] if law == LAW_NFTSM else 0.0
                    for q in range(nl):
                        zz1 = z1a[a, q]
                        zz2 = z2a[a, q]
                        az1 = abs(zz1)
                        az2 = abs(zz2)
                        p1 = PP[0, a, q]  # |z1|^gamma
                        p2 = PP[1, a, q]  # |z2|^(p/q)
                        reg = PP[2, a, q]  # |z2|_d^(1-p/q)
                        s = (zz1 + ki * math.copysign(p1, zz1)
                             + k2inv[a] * math.copysign(p2, zz2))
                        # |z1|^(gamma-1) = |z1|^gamma / |z1|; |z2|^(2-p/q) = z2^2 / |z2|^(p/q)
                        pg1 = p1 / az1 if az1 > 1e-200 else 0.0
                        fast = 1.0 + gam * ki * pg1
                        p22 = (az2 * az2) / p2 if az2 > 1e-200 else 0.0
                        # bounded form of (36)-(37), NOTES.md item 6 (control/laws.py)
                        core = math.copysign(p22, zz2) - chi * zz1 * reg
                        v = -(k2[a] / pq) * (core * fast + reg * (
                            eps * s + eta * min(1.0, max(-1.0, s / phi))))
                        ades[a, q] = v - chi * z1da[a, q]
                # a_des - A21 x1 - A22 x2 - F2 ghat
                for q in range(nl):
                    acc[q] = 0.0
                for j in range(kk):
                    _madd(acc, kA21[a, j], A21, A21l, a, j, xh, j, nl)
                    _madd(acc, kA22[a, j], A22, A22l, a, j, xh, kk + j, nl)
                for j in range(r):
                    _madd(acc, kF2[a, j], F2, F2l, a, j, gh, j, nl)
                for q in range(nl):
                    ades[a, q] -= acc[q]
            for c in range(m):
                for q in range(nl):
                    acc[q] = -fk[c, q]
                for a in range(kk):
                    _madd(acc, kB2[c, a], B2pinv, B2l, c, a, ades, a, nl)
                for q in range(nl):
                    u[c, q] = acc[q]
                    uf[c, q] = acc[q] + fk[c, q]
            # ---- record, (time, component, run): a block writes whole rows of lanes
            if k % rec_every == 0:
                for q in range(nl):
                    o_mode[rec, lo + q] = mode[q]
                for i in range(n):
                    for q in range(nl):
                        o_x[rec, i, lo + q] = x[i, q]
                    for q in range(nl):
                        o_xhat[rec, i, lo + q] = xh[i, q]
                for i in range(r):
                    for q in range(nl):
                        o_g[rec, i, lo + q] = gk[i, q]
                    for q in range(nl):
                        o_ghat[rec, i, lo + q] = gh[i, q]
                for i in range(m):
                    for q in range(nl):
                        o_u[rec, i, lo + q] = u[i, q]
                rec += 1
            if k == nsteps:
                break
            # ---- 3. observer update: z = [xhat; eta], exact model, held u + f and e_y
            for i in range(nz):
                for q in range(nl):
                    acc[q] = 0.0
                for j in range(n):
                    _madd(acc, kPhi[i, j], Phi, Phl, i, j, xh, j, nl)
                for j in range(r):
                    _madd(acc, kPhi[i, n + j], Phi, Phl, i, n + j, etah, j, nl)
                for j in range(m):
                    _madd(acc, kGu[i, j], Gu, Gul, i, j, uf, j, nl)
                for j in range(p):
                    _madd(acc, kGe[i, j], Ge, Gel, i, j, ey, j, nl)
                for q in range(nl):
                    xs[i, q] = acc[q]
            for i in range(n):
                for q in range(nl):
                    xh[i, q] = xs[i, q]
            for i in range(r):
                for q in range(nl):
                    etah[i, q] = xs[n + i, q]
            # ---- 4. plant over [t, t + Ts], split at switches
            tend = (k + 1) * Ts
            for q in range(nl):
                tc[q] = t
            while True:
                # a lane takes its switches when it reaches them (rare: a branch per lane);
                # the segment ends are then computed for all lanes at once
                for q in range(nl):
                    if nxt[q] <= tc[q]:
                        _advance(q, tc[q], mode, ptr, path_t, path_m, path_off[lo + q + 1])
                        nxt[q] = (path_t[ptr[q]] if ptr[q] < path_off[lo + q + 1]
                                  else math.inf)
                        if lmode[q] != mode[q]:
                            _load_lane(q, mode[q], A, B, F, C, K, Phi, Gu, Ge, A21, A22, F2,
                                       B2pinv, Al, Bl, Fl, Cl, Kl, Phl, Gul, Gel, A21l, A22l,
                                       F2l, B2l)
                            lmode[q] = mode[q]
                nbusy = 0
                nreg = 0
                for q in range(nl):
                    tq = min(nxt[q], tend)
                    te[q] = tq
                    h[q] = (tq - tc[q]) / S
                    nbusy += 1 if tq > tc[q] else 0
                    nreg += 1 if (tc[q] == t) & (tq == tend) else 0
                if nbusy == 0:
                    break
                # every lane on the regular grid (no switch inside, shared signals): the
                # forcing comes from the signal table, for all lanes at once
                regular_all = (not per_run_signals) and nreg == nl
                for i in range(n):
                    for q in range(nl):
                        acc[q] = 0.0
                    for j in range(m):
                        _madd(acc, kB[i, j], B, Bl, i, j, u, j, nl)
                    for q in range(nl):
                        bu[i, q] = acc[q]
                for st in range(S):
                    # forcing at the three stage times of this sub-step
                    # B_i f(t_s) + F_i g(t_s) is summed in the same order on every path (zero,
                    # then the B terms, then the F terms), so a lane's forcing has the same
                    # bits whether its block has a switching lane or not
                    if regular_all:
                        for sidx in range(3):
                            jt = 2 * S * k + 2 * st + sidx
                            for i in range(n):
                                if not forced[i]:  # no B or F entry: bu + 0, exactly bu
                                    for q in range(nl):
                                        frc[sidx, i, q] = bu[i, q] + 0.0
                                    continue
                                for q in range(nl):
                                    acc[q] = 0.0
                                for c in range(nsig_f):
                                    _maddc(acc, kB[i, c], B, Bl, i, c, tab_f[jt, c], nl)
                                for c in range(nsig_g):
                                    _maddc(acc, kF[i, c], F, Fl, i, c, tab_g[jt, c], nl)
                                for q in range(nl):
                                    frc[sidx, i, q] = bu[i, q] + acc[q]
                    else:
                        for q in range(nl):
                            md = mode[q]
                            regular = ((not per_run_signals) and tc[q] == t
                                       and te[q] == tend)
                            prm = params[:, lo + q]
                            for sidx in range(3):
                                if h[q] == 0.0:
                                    for i in range(n):
                                        frc[sidx, i, q] = 0.0
                                    continue
                                if regular:
                                    jt = 2 * S * k + 2 * st + sidx
                                    for i in range(n):
                                        v = 0.0
                                        for c in range(nsig_f):
                                            if kB[i, c]:
                                                v += B[md, i, c] * tab_f[jt, c]
                                        for c in range(nsig_g):
                                            if kF[i, c]:
                                                v += F[md, i, c] * tab_g[jt, c]
                                        frc[sidx, i, q] = bu[i, q] + v
                                    continue
                                ts_ = tc[q] + (st + 0.5 * sidx) * h[q]
                                _eval_signals(code, consts, starts, cstarts, g0, g1, ts_, prm,
                                              sg, 0, stack)
                                _eval_signals(code, consts, starts, cstarts, f0, f1, ts_, prm,
                                              sf, 0, stack)
                                for i in range(n):
                                    v = bu[i, q]
                                    for j2 in range(nsig_f):
                                        v += B[md, i, j2] * sf[0, j2]
                                    for j2 in range(nsig_g):
                                        v += F[md, i, j2] * sg[0, j2]
                                    frc[sidx, i, q] = v
                    # RK4 stages: k1 at x, k2 and k3 at the midpoint, k4 at the end
                    for stage in range(4):
                        sidx = 0 if stage == 0 else (1 if stage < 3 else 2)
                        if stage > 0:
                            cstep = 0.5 if stage < 3 else 1.0
                            for i in range(n):
                                for q in range(nl):
                                    xs[i, q] = x[i, q] + cstep * h[q] * kst[stage - 1, i, q]
                        src = x if stage == 0 else xs
                        for i in range(n):
                            ks = kst[stage, i]  # the stage derivative is its own accumulator
                            for q in range(nl):
                                ks[q] = frc[sidx, i, q]
                            for j in range(n):
                                _madd(ks, kA[i, j], A, Al, i, j, src, j, nl)
                    for i in range(n):
                        for q in range(nl):
                            x[i, q] += (h[q] / 6.0) * (kst[0, i, q] + 2.0 * kst[1, i, q]
                                                       + 2.0 * kst[2, i, q] + kst[3, i, q])
                for q in range(nl):
                    tc[q] = te[q]
            # a switch exactly at t_{k+1} holds from t_{k+1} on (right-continuous path)
            for q in range(nl):
                if nxt[q] <= tend:
                    _advance(q, tend, mode, ptr, path_t, path_m, path_off[lo + q + 1])
                    nxt[q] = path_t[ptr[q]] if ptr[q] < path_off[lo + q + 1] else math.inf
            # ---- divergence: non-finite or beyond the bound stops the lane
            for q in range(nl):
                okv[q] = True
            # (& rather than 'and': no branch per element, so the loops vectorise)
            for i in range(n):
                for q in range(nl):
                    okv[q] = okv[q] & (abs(x[i, q]) <= bound) & (abs(xh[i, q]) <= bound)
            for i in range(r):
                for q in range(nl):
                    okv[q] = okv[q] & (abs(etah[i, q]) <= bound)
            for q in range(nl):
                if not okv[q] and alive[q]:
                    bad = -1
                    for i in range(n):
                        if not (abs(x[i, q]) <= bound and abs(xh[i, q]) <= bound):
                            bad = i
                            break
                    if bad < 0:
                        for i in range(r):
                            if not abs(etah[i, q]) <= bound:
                                bad = n + i
                                break
                    rr = lo + q
                    alive[q] = False
                    status[rr] = 1
                    div_step[rr] = k + 1
                    div_state[rr] = bad
                if not alive[q]:
                    for i in range(n):
                        x[i, q] = 0.0
                        xh[i, q] = 0.0
                    for i in range(r):
                        etah[i, q] = 0.0
