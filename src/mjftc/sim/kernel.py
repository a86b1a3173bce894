"""The compiled closed-loop kernel: plant, observer and controller over a batch of runs.

Layout: every array that varies per run has the run index last (``x[i, r]``), so the loops
over the runs of a block are innermost and contiguous and the compiler can vectorise across
runs. Blocks of ``LANES`` runs are distributed over threads with ``prange``. Every run's
arithmetic is independent of the other runs of its block, so a run's trajectory does not
depend on the block size, the chunking or the thread count.

One control interval [t_k, t_k + Ts] (the flight computer's cycle):

1. sample y_k = C_i x(t_k) and e_y = y_k - C_i xhat_k (mode i = r(t_k) is known);
2. control u_k from (xhat_k, ghat_k) by the law of :mod:`mjftc.control.laws`, held (ZOH);
   (ghat_k = eta_k + zeta K_i e_y,k, the FAFE law (28) in integrated form);
3. observer (26) with (28), state z = [xhat; eta]: exact model propagation with u + f and
   the innovation held (see :mod:`mjftc.estimation.adaptive`):
   z_{k+1} = Phi_i z_k + Gu_i (u_k + f_k) + Ge_i e_y,k;
4. plant (17) by RK4, ``S`` steps per segment, the interval split at each mode switch so the
   plant switches at the exact sampled instant.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba import prange

from ..model.signals import eval_program

LANES = 64

# controller laws (names in mjftc.control.laws.LAWS)
LAW_NFTSM, LAW_NTSM, LAW_SMC, LAW_PD = 0, 1, 2, 3

_opts = dict(cache=True, error_model="numpy", nogil=True)


@numba.njit(inline="always", **_opts)
def _pw(z, a):
    """|z|^a for a > 0, branch-free (0 at z = 0): exp(a log|z|)."""
    return math.exp(a * math.log(abs(z) + 1e-300))


@numba.njit(inline="always", **_opts)
def _sat(v):
    return min(1.0, max(-1.0, v))


@numba.njit(inline="always", **_opts)
def _advance(q, tnow, mode, ptr, path_t, path_m, end):
    """Take every switch of lane q at or before tnow."""
    while ptr[q] < end and path_t[ptr[q]] <= tnow:
        mode[q] = path_m[ptr[q]]
        ptr[q] += 1


@numba.njit(**_opts)
def _eval_signals(code, consts, starts, cstarts, first, last, t, params, out, j):
    for c in range(first, last):
        out[j, c - first] = eval_program(code, consts, starts[c], starts[c + 1], cstarts[c], t,
                                         params)


@numba.njit(parallel=True, **_opts)
def run_kernel(
    # plant (17)
    A, B, F, C,
    # observer (26), (28): z = [xhat; eta] discretised; K = Lambda T_i
    Phi, Gu, Ge, K, zeta,
    # controller, second-order form (29)
    law, A21, A22, B2pinv, F2, xd, k1inv, k2, k2inv, pq, gam, eps, chi, eta, phi, z2floor,
    c_smc, kp, kd,
    # signals: compiled programs, channel slices, per-run parameters (P, R)
    code, consts, starts, cstarts, g0, g1, f0, f1, params, per_run_signals,
    # mode paths, ragged: times/modes of run r are [off[r], off[r+1])
    path_t, path_m, path_off,
    # initial conditions (n, R), (n, R), (r, R): eta_0 = ghat_0 (e_y(0) term added at k = 0)
    x0, xhat0, ghat0,
    # time grid
    Ts, nsteps, S, rec_every, bound,
    # outputs
    o_mode, o_x, o_xhat, o_g, o_ghat, o_u, status, div_step, div_state,
):
    n = A.shape[1]
    m = B.shape[2]
    r = F.shape[2]
    p = C.shape[1]
    kk = A21.shape[1]
    R = x0.shape[1]
    nblocks = (R + LANES - 1) // LANES
    nsig_g = g1 - g0
    nsig_f = f1 - f0
    for b in prange(nblocks):
        lo = b * LANES
        nl = min(LANES, R - lo)
        x = np.empty((n, nl))
        xh = np.empty((n, nl))
        gh = np.empty((r, nl))
        etah = np.empty((r, nl))
        ey = np.empty((p, nl))
        y = np.empty((p, nl))
        u = np.empty((m, nl))
        fk = np.empty((m, nl))
        gk = np.empty((r, nl))
        mode = np.empty(nl, np.int64)
        ptr = np.empty(nl, np.int64)  # index of the next switch in the path
        alive = np.ones(nl, np.bool_)
        tc = np.empty(nl)  # current integration time of each lane
        te = np.empty(nl)  # end of the lane's current segment
        h = np.empty(nl)
        # RK4 work
        k1 = np.empty((n, nl))
        k2_ = np.empty((n, nl))
        k3 = np.empty((n, nl))
        k4 = np.empty((n, nl))
        xs = np.empty((n + r, nl))
        frc = np.empty((3, n, nl))  # forcing B(u+f)+Fg at the stage times t, t+h/2, t+h
        tabg = np.empty((2 * S + 1, max(nsig_g, 1)))
        tabf = np.empty((2 * S + 1, max(nsig_f, 1)))
        sg = np.empty((1, max(nsig_g, 1)))
        sf = np.empty((1, max(nsig_f, 1)))
        sf3 = np.empty((3, max(nsig_f, 1)))
        tmp = np.empty(max(n, m, r, p, kk))
        for q in range(nl):
            rr = lo + q
            for i in range(n):
                x[i, q] = x0[i, rr]
                xh[i, q] = xhat0[i, rr]
            for i in range(r):
                etah[i, q] = ghat0[i, rr]
            mode[q] = path_m[path_off[rr]]
            ptr[q] = path_off[rr] + 1
            status[rr] = 0
            div_step[rr] = -1
            div_state[rr] = -1
        rec = 0
        for k in range(nsteps + 1):
            t = k * Ts
            # ---- signals: g(t_k) for the record; the known f averaged over the coming interval
            # (Simpson), which the flight computer can compute since f is a known function of t
            for q in range(nl):
                prm = params[:, lo + q]
                if per_run_signals or q == 0:
                    _eval_signals(code, consts, starts, cstarts, g0, g1, t, prm, sg, 0)
                    _eval_signals(code, consts, starts, cstarts, f0, f1, t, prm, sf3, 0)
                    _eval_signals(code, consts, starts, cstarts, f0, f1, t + 0.5 * Ts, prm, sf3, 1)
                    _eval_signals(code, consts, starts, cstarts, f0, f1, t + Ts, prm, sf3, 2)
                for c in range(nsig_g):
                    gk[c, q] = sg[0, c]
                for c in range(nsig_f):
                    fk[c, q] = (sf3[0, c] + 4.0 * sf3[1, c] + sf3[2, c]) / 6.0
            # ---- 1. measurement and output error
            for a in range(p):
                for q in range(nl):
                    acc = 0.0
                    acc2 = 0.0
                    md = mode[q]
                    for j in range(n):
                        acc += C[md, a, j] * x[j, q]
                        acc2 += C[md, a, j] * xh[j, q]
                    y[a, q] = acc
                    ey[a, q] = acc - acc2
            # ghat_k = eta_k + zeta K_i e_y,k  (eq. (28) integrated; the first sample has no
            # e_y history, so eta_0 = ghat_0 - zeta K e_y,0 makes ghat_0 the given initial value)
            for i in range(r):
                for q in range(nl):
                    md = mode[q]
                    acc = 0.0
                    for j in range(p):
                        acc += K[md, i, j] * ey[j, q]
                    if k == 0:
                        etah[i, q] -= zeta * acc
                    gh[i, q] = etah[i, q] + zeta * acc
            # ---- 2. control law (acceleration command per axis, then the input)
            for a in range(kk):
                for q in range(nl):
                    md = mode[q]
                    z1 = xh[a, q] - xd[a]
                    z1d = xh[kk + a, q]  # x2 - xd', xd constant
                    z2 = z1d + chi * z1
                    if law == LAW_PD:
                        v = -kp * z1 - kd * z1d
                        ades = v
                    elif law == LAW_SMC:
                        s = z1d + c_smc * z1
                        ades = -c_smc * z1d - eps * s - eta * _sat(s / phi)
                    else:
                        ki = k1inv[a] if law == LAW_NFTSM else 0.0
                        az1 = abs(z1)
                        s = (z1 + ki * math.copysign(_pw(z1, gam), z1)
                             + k2inv[a] * math.copysign(_pw(z2, pq), z2))
                        fast = 1.0 + gam * ki * _pw(az1, gam - 1.0)
                        # bounded form: |z2|^(1-p/q) z1' = sig(z2)^(2-p/q) - chi z1 |z2|^(1-p/q)
                        # with the singular factor regularised by z2floor (NOTES.md item 6)
                        reg = math.exp(0.5 * (1.0 - pq) * math.log(z2 * z2 + z2floor * z2floor))
                        core = math.copysign(_pw(z2, 2.0 - pq), z2) - chi * z1 * reg
                        # reaching term with eq. (37)'s factor, regularised: s' ~ -eps s
                        v = -(k2[a] / pq) * (core * fast + reg * (eps * s + eta * _sat(s / phi)))
                        ades = v - chi * z1d
                    # a_des - A21 x1 - A22 x2 - F2 ghat
                    acc = ades
                    for j in range(kk):
                        acc -= A21[md, a, j] * xh[j, q] + A22[md, a, j] * xh[kk + j, q]
                    for j in range(r):
                        acc -= F2[md, a, j] * gh[j, q]
                    k1[a, q] = acc  # scratch: desired B2 (u + f)
            for c in range(m):
                for q in range(nl):
                    md = mode[q]
                    acc = 0.0
                    for a in range(kk):
                        acc += B2pinv[md, c, a] * k1[a, q]
                    u[c, q] = acc - fk[c, q]
            # ---- record
            if k % rec_every == 0:
                for q in range(nl):
                    rr = lo + q
                    o_mode[rec, rr] = mode[q]
                    for i in range(n):
                        o_x[rec, i, rr] = x[i, q]
                        o_xhat[rec, i, rr] = xh[i, q]
                    for i in range(r):
                        o_g[rec, i, rr] = gk[i, q]
                        o_ghat[rec, i, rr] = gh[i, q]
                    for i in range(m):
                        o_u[rec, i, rr] = u[i, q]
                rec += 1
            if k == nsteps:
                break
            # ---- 3. observer update: z = [xhat; eta], exact model, held u + f and e_y
            nz = n + r
            for i in range(nz):
                for q in range(nl):
                    md = mode[q]
                    acc = 0.0
                    for j in range(n):
                        acc += Phi[md, i, j] * xh[j, q]
                    for j in range(r):
                        acc += Phi[md, i, n + j] * etah[j, q]
                    for j in range(m):
                        acc += Gu[md, i, j] * (u[j, q] + fk[j, q])
                    for j in range(p):
                        acc += Ge[md, i, j] * ey[j, q]
                    xs[i, q] = acc
            for i in range(n):
                for q in range(nl):
                    xh[i, q] = xs[i, q]
            for i in range(r):
                for q in range(nl):
                    etah[i, q] = xs[n + i, q]
            # ---- 4. plant over [t, t + Ts], split at switches
            tend = (k + 1) * Ts
            hreg = Ts / S
            if not per_run_signals:
                prm = params[:, lo]
                for j in range(2 * S + 1):
                    tj = t + 0.5 * j * hreg
                    _eval_signals(code, consts, starts, cstarts, g0, g1, tj, prm, tabg, j)
                    _eval_signals(code, consts, starts, cstarts, f0, f1, tj, prm, tabf, j)
            for q in range(nl):
                tc[q] = t
            while True:
                busy = False
                for q in range(nl):
                    _advance(q, tc[q], mode, ptr, path_t, path_m, path_off[lo + q + 1])
                    nxt = path_t[ptr[q]] if ptr[q] < path_off[lo + q + 1] else math.inf
                    te[q] = min(nxt, tend)
                    h[q] = (te[q] - tc[q]) / S
                    if te[q] > tc[q]:
                        busy = True
                if not busy:
                    break
                for st in range(S):
                    # forcing at the three stage times of this sub-step, per lane
                    for q in range(nl):
                        md = mode[q]
                        regular = (not per_run_signals) and tc[q] == t and te[q] == tend
                        prm = params[:, lo + q]
                        for sidx in range(3):
                            if h[q] == 0.0:
                                for i in range(n):
                                    frc[sidx, i, q] = 0.0
                                continue
                            if regular:
                                j = 2 * st + sidx
                                for c in range(nsig_g):
                                    sg[0, c] = tabg[j, c]
                                for c in range(nsig_f):
                                    sf[0, c] = tabf[j, c]
                            else:
                                ts_ = tc[q] + (st + 0.5 * sidx) * h[q]
                                _eval_signals(code, consts, starts, cstarts, g0, g1, ts_, prm,
                                              sg, 0)
                                _eval_signals(code, consts, starts, cstarts, f0, f1, ts_, prm,
                                              sf, 0)
                            for i in range(n):
                                acc = 0.0
                                for j2 in range(m):
                                    acc += B[md, i, j2] * (u[j2, q] + sf[0, j2])
                                for j2 in range(r):
                                    acc += F[md, i, j2] * sg[0, j2]
                                frc[sidx, i, q] = acc
                    # RK4 stages, vectorised over lanes
                    for i in range(n):
                        for q in range(nl):
                            md = mode[q]
                            acc = frc[0, i, q]
                            for j in range(n):
                                acc += A[md, i, j] * x[j, q]
                            k1[i, q] = acc
                    for i in range(n):
                        for q in range(nl):
                            xs[i, q] = x[i, q] + 0.5 * h[q] * k1[i, q]
                    for i in range(n):
                        for q in range(nl):
                            md = mode[q]
                            acc = frc[1, i, q]
                            for j in range(n):
                                acc += A[md, i, j] * xs[j, q]
                            k2_[i, q] = acc
                    for i in range(n):
                        for q in range(nl):
                            xs[i, q] = x[i, q] + 0.5 * h[q] * k2_[i, q]
                    for i in range(n):
                        for q in range(nl):
                            md = mode[q]
                            acc = frc[1, i, q]
                            for j in range(n):
                                acc += A[md, i, j] * xs[j, q]
                            k3[i, q] = acc
                    for i in range(n):
                        for q in range(nl):
                            xs[i, q] = x[i, q] + h[q] * k3[i, q]
                    for i in range(n):
                        for q in range(nl):
                            md = mode[q]
                            acc = frc[2, i, q]
                            for j in range(n):
                                acc += A[md, i, j] * xs[j, q]
                            k4[i, q] = acc
                    for i in range(n):
                        for q in range(nl):
                            x[i, q] += (h[q] / 6.0) * (k1[i, q] + 2.0 * k2_[i, q]
                                                       + 2.0 * k3[i, q] + k4[i, q])
                for q in range(nl):
                    tc[q] = te[q]
            # a switch exactly at t_{k+1} holds from t_{k+1} on (right-continuous path)
            for q in range(nl):
                _advance(q, tend, mode, ptr, path_t, path_m, path_off[lo + q + 1])
            # ---- divergence: non-finite or beyond the bound stops the lane
            for q in range(nl):
                if alive[q]:
                    bad = -1
                    for i in range(n):
                        v1 = x[i, q]
                        v2 = xh[i, q]
                        if not (abs(v1) <= bound and abs(v2) <= bound):
                            bad = i
                            break
                    if bad < 0:
                        for i in range(r):
                            if not abs(etah[i, q]) <= bound:
                                bad = n + i
                                break
                    if bad >= 0:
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
