# ruff: noqa: F401, F821, F841
"""Template of the closed-loop kernel; :mod:`mjftc.sim.kernel.codegen` completes it for one
structure.

This file is text, never imported: the generator replaces each ``#@NAME`` line with code
written for the structure of the problem (its dimensions and which matrix entries are zero,
equal in every mode, or mode-dependent), and the header with constants (the rows of the
work arrays). Everything else is the same for every structure.

Why generated. Per lane and control step the loop does a few hundred multiply-adds with
sparse, mostly constant matrices. Written generically, each multiply-add is its own lane
loop through memory (load, multiply, add, store), which left the kernel at about 110 ns per
lane-step, most of it moving data. Generated, the hot parts (measurement and FAFE estimate,
control law, observer update, RK4 on the regular grid) are each one loop over the lanes with
the whole computation in registers, the zero entries absent and the constants hoisted.

Layout. Every per-lane quantity of a block is a row of one work array ``W`` (rows of ``L``
lanes), and every lane-major copy of a mode-dependent matrix a row of ``ML``: with ``L`` a
compile-time constant, LLVM proves the rows disjoint and vectorises the fused loops across
lanes without run-time alias checks. The last block is padded with copies of the last run
(never stored); a single run is a block of one run and ``LANES - 1`` copies.

Bits. Every sum is formed in the order of the generic loops it replaces (zero, then the
terms in index order), no fast-math, so a lane's trajectory does not depend on the block,
the chunking, the thread count or whether its block took the fused or the generic branch
(the generic branch handles blocks with a lane switching mode inside the interval, or
per-run signals).

One control interval [t_k, t_k + Ts] (the flight computer's cycle):

1. sample e_y = y_k - C_i xhat_k = C_i (x(t_k) - xhat_k) (mode i = r(t_k) is known);
2. control u_k from (xhat_k, ghat_k) by the law of :mod:`mjftc.control`, held (ZOH)
   (ghat_k = eta_k + zeta K_i e_y,k, the FAFE law (28) in integrated form);
3. observer (26) with (28), state z = [xhat; eta]: exact model propagation with u + f and
   the innovation held (see :mod:`mjftc.estimation.adaptive`, :mod:`mjftc.estimation.fafe`):
   z_{k+1} = Phi_i z_k + Gu_i (u_k + f_k) + Ge_i e_y,k;
4. plant (17) by RK4, ``S`` steps per segment, the interval split at each mode switch so the
   plant switches at the exact sampled instant.

The known f used by controller and observer is its Simpson average over the coming interval.

Flight runs (``flight``: ``[sensors]`` other than ideal, or ``[mode_information]`` other
than known; run-time flags and arrays, the same compiled structure). Steps 1 and 3 then
run as :func:`mjftc.sim.reference.reference_run` runs them: at t_k the believed mode b_k
(its path made before the kernel, :func:`mjftc.model.mode_information.believed_path`) whose
matrices the observer and the controller read (C, K, Phi, Gu, Ge, the second-order form,
B_i^+: the lane copies ``ML``, reloaded when b_k changes), y_k = C_i x(t_k) through the true
mode's C (``Ctl``), the IMU's errors on the plant's ``imu_channels`` (counter-based draws of
(seed, run, k), :mod:`.draws`, :mod:`mjftc.model.sensors`), the delay of ``dly`` whole
samples, then e_y = y_{k-d} - C_b xhat_k. The plant's A, B, F follow the true mode. With
``flight`` false none of this runs: the known-mode, ideal-sensor loop above, unchanged.

The parameters of ``run_kernel`` and ``_block`` are the fields of
:class:`mjftc.sim.kernel.args.KernelArgs`, in order (documented there).
"""

import math

import numba
import numpy as np

from mjftc.model.signals import STACK
from mjftc.sim.kernel.draws import _delay_push, _imu_errors, _key
from mjftc.sim.kernel.lanes import (
    _TINY,
    LANES,
    _advance,
    _eval_signals,
    _fence,
    _load_computer,
    _load_lane,
    _load_plant,
    _opts,
    _spow,
    _stream,
    run_blocks,
)

#@HEADER


@numba.njit(**_opts)
def _block(
    b,
    #@PARAMS
):
    """Block b of the batch: lanes b L .. b L + L - 1, every control step."""
    n = A.shape[1]
    m = B.shape[2]
    r = F.shape[2]
    p = C.shape[1]
    kk = A21.shape[1]
    nz = n + r
    R = x0.shape[1]
    L = LANES
    nsig_g = g1 - g0
    nsig_f = f1 - f0
    lo = b * L
    nv = min(L, R - lo)  # lanes holding runs; the others repeat run R - 1, never stored
    nl = L
    #@HOIST
    stack = np.empty(STACK)
    W = np.zeros(NROWS * L)
    W2 = W.reshape((NROWS, L))
    x = W2[O_X:O_X + n]
    xh = W2[O_XH:O_XH + n]
    etah = W2[O_ETAH:O_ETAH + r]
    fk = W2[O_FK:O_FK + m]
    gk = W2[O_GK:O_GK + r]
    nxt = W2[O_NXT]  # time of the lane's next switch (inf: none)
    tc = W2[O_TC]
    te = W2[O_TE]
    h = W2[O_H]
    bu = W2[O_BU:O_BU + n]  # B_i u, constant over the interval
    frc = W[O_FRC * L:(O_FRC + 3 * n) * L].reshape((3, n, L))  # B (u + f) + F g
    mode = np.empty(L, np.int64)
    ptr = np.empty(L, np.int64)
    pend = np.empty(L, np.int64)  # end of the lane's path in path_t
    # flight runs: the believed mode's path, the true mode's C, the measurement, its delay
    # ring, the gyro bias and the sample's normals (small and unused otherwise)
    bmode = np.empty(L, np.int64)
    bptr = np.empty(L, np.int64)
    bend = np.empty(L, np.int64)
    keys = np.empty(L, np.uint64)
    Ctl = np.zeros((p, n, L))
    ym = np.zeros((p, L))
    ybuf = np.zeros((dly + 1 if flight else 1, p, L))
    bias = np.zeros((3, L))
    nrm = np.zeros((10, L))
    alive = np.ones(L, np.bool_)
    ib = 0  # brk[ib]: the block's next signal break after t (inf: none)
    okv = np.empty(L, np.bool_)
    sg = np.empty((1, max(nsig_g, 1)))
    sf = np.empty((1, max(nsig_f, 1)))
    sf3 = np.empty((3, max(nsig_f, 1)))
    # lane-major copies of the mode-dependent matrices (refreshed when a lane switches):
    # unit-stride loads across lanes instead of gathers A[mode[q], i, j]
    lmode = np.full(L, -1, np.int64)
    ML = np.zeros(NML * L)
    Al = ML[M_A * L:(M_A + n * n) * L].reshape((n, n, L))
    Bl = ML[M_B * L:(M_B + n * m) * L].reshape((n, m, L))
    Fl = ML[M_F * L:(M_F + n * r) * L].reshape((n, r, L))
    Cl = ML[M_C * L:(M_C + p * n) * L].reshape((p, n, L))
    Kl = ML[M_K * L:(M_K + r * p) * L].reshape((r, p, L))
    Phl = ML[M_PHI * L:(M_PHI + nz * nz) * L].reshape((nz, nz, L))
    Gul = ML[M_GU * L:(M_GU + nz * m) * L].reshape((nz, m, L))
    Gel = ML[M_GE * L:(M_GE + nz * p) * L].reshape((nz, p, L))
    A21l = ML[M_A21 * L:(M_A21 + kk * kk) * L].reshape((kk, kk, L))
    A22l = ML[M_A22 * L:(M_A22 + kk * kk) * L].reshape((kk, kk, L))
    F2l = ML[M_F2 * L:(M_F2 + kk * r) * L].reshape((kk, r, L))
    B2l = ML[M_B2 * L:(M_B2 + m * kk) * L].reshape((m, kk, L))
    for q in range(nl):
        rr = min(lo + q, R - 1)
        for i in range(n):
            x[i, q] = x0[i, rr]
            xh[i, q] = xhat0[i, rr]
        for i in range(r):
            etah[i, q] = ghat0[i, rr]
        mode[q] = path_m[path_off[rr]]
        ptr[q] = path_off[rr] + 1
        pend[q] = path_off[rr + 1]
        nxt[q] = path_t[ptr[q]] if ptr[q] < pend[q] else math.inf
        _load_lane(q, mode[q], A, B, F, C, K, Phi, Gu, Ge, A21, A22, F2, B2pinv,
                   Al, Bl, Fl, Cl, Kl, Phl, Gul, Gel, A21l, A22l, F2l, B2l)
        lmode[q] = mode[q]
        if flight:
            bmode[q] = bpath_m[bpath_off[rr]]
            bptr[q] = bpath_off[rr] + 1
            bend[q] = bpath_off[rr + 1]
            keys[q] = _key(seed, runs[rr])
            _load_plant(q, mode[q], A, B, F, C, Al, Bl, Fl, Ctl)
            _load_computer(q, bmode[q], C, K, Phi, Gu, Ge, A21, A22, F2, B2pinv,
                           Cl, Kl, Phl, Gul, Gel, A21l, A22l, F2l, B2l)
    for q in range(nv):
        status[lo + q] = 0
        div_step[lo + q] = -1
        div_state[lo + q] = -1
    ndead = 0
    rec = 0
    # a lane's matrices are reloaded wherever its mode changes (the switch handling
    # below), so the loop never scans the lanes for a stale copy
    for k in range(nsteps + 1):
        t = k * Ts
        # ---- signals: g(t_k) for the record; f averaged over the coming interval
        if per_run_signals:
            for q in range(nl):
                prm = params[:, min(lo + q, R - 1)]
                _eval_signals(code, consts, starts, cstarts, g0, g1, t, prm, sg, 0, stack)
                _eval_signals(code, consts, starts, cstarts, f0, f1, t, prm, sf3, 0, stack)
                _eval_signals(code, consts, starts, cstarts, f0, f1, t + 0.5 * Ts, prm,
                              sf3, 1, stack)
                _eval_signals(code, consts, starts, cstarts, f0, f1, t + Ts, prm, sf3, 2,
                              stack, True)
                for c in range(nsig_g):
                    gk[c, q] = sg[0, c]
                for c in range(nsig_f):
                    fk[c, q] = (sf3[0, c] + 4.0 * sf3[1, c] + sf3[2, c]) / 6.0
        else:
            base = 2 * S * k
            for c in range(nsig_g):
                v = tab_g[base, c]
                for q in range(nl):
                    W[(O_GK + c) * L + q] = v  # flat rows: a vector store (gk[c] = v)
            for c in range(nsig_f):
                v = (tab_f[base, c] + 4.0 * tab_f[base + S, c]
                     + tab_fl[base + 2 * S, c]) / 6.0
                for q in range(nl):
                    W[(O_FK + c) * L + q] = v
        # ---- 1. output error e_y = C_i (x - xhat) and ghat_k = eta_k + zeta K_i e_y,k
        # (eq. (28) integrated; at k = 0 eta_0 is set so that ghat_0 is the given value);
        # the control law's errors z1, z1', z2
        kz = k == 0
        if flight:
            # the believed mode b_k (rare switches: a count, then a branch per lane)
            nsw = 0
            for q in range(nl):
                nsw += 1 if (bptr[q] < bend[q] and bpath_t[bptr[q]] <= t) else 0
            for q in range(nl if nsw else 0):
                bm = bmode[q]
                _advance(q, t, bmode, bptr, bpath_t, bpath_m, bend[q])
                if bmode[q] != bm:
                    _load_computer(q, bmode[q], C, K, Phi, Gu, Ge, A21, A22, F2, B2pinv,
                                   Cl, Kl, Phl, Gul, Gel, A21l, A22l, F2l, B2l)
            # y_k = C_i x(t_k), the true mode's C
            #@MEASURE_Y
            if imu:
                _imu_errors(keys, k, nl, nrm, ym, bias, imu_rate, imu_ang, sig_g, walk, sig_a)
            seen = _delay_push(ybuf, ym, k, dly, nl)
            # e_y = y_{k-d} - C_b xhat_k, ghat_k (eq. (28) integrated), z1, z1'
            #@CORRECT_MEASURED
        else:
            pass  # (the template is valid Python; the generator writes the block below)
            #@MEASURE
        # ---- 2. control law: desired acceleration per axis, then the input
        #@CONTROL
        # ---- record, (time, component, run): a block writes whole rows of lanes
        if k % rec_every == 0:
            for q in range(nv):
                o_mode[rec, lo + q] = mode[q]
            for q in range(nv if flight else 0):
                o_bel[rec, lo + q] = bmode[q]
            # (the work rows read flat, W[row * L + q]; streaming stores: lanes._stream)
            for i in range(n):
                for q in range(nv):
                    _stream(o_x, rec, i, lo + q, W[(O_X + i) * L + q])
                for q in range(nv):
                    _stream(o_xhat, rec, i, lo + q, W[(O_XH + i) * L + q])
            for i in range(r):
                for q in range(nv):
                    _stream(o_g, rec, i, lo + q, W[(O_GK + i) * L + q])
                for q in range(nv):
                    _stream(o_ghat, rec, i, lo + q, W[(O_GH + i) * L + q])
            for i in range(m):
                for q in range(nv):
                    _stream(o_u, rec, i, lo + q, W[(O_U + i) * L + q])
            rec += 1
        if k == nsteps:
            break
        # ---- 3. observer update: z = [xhat; eta], exact model, held u + f and e_y
        #@OBSERVER
        # ---- 4. plant over [t, t + Ts], split at switches
        tend = (k + 1) * Ts
        # every lane starts the interval at t: the next break is one number for the block;
        # only an interval with a break strictly inside splits there (rare)
        while brk[ib] <= t:
            ib += 1
        inner = brk[ib] < tend
        # the usual interval: no lane switches before t_{k+1} and no signal break inside,
        # shared signals: every lane takes the one regular segment [t, t_{k+1}] straight
        # away, with the h the bookkeeping below would compute, (t_{k+1} - t) / S (a switch
        # exactly at t_{k+1} is taken after the interval, as below)
        nearly = 0
        for q in range(nl):
            nearly += 1 if nxt[q] < tend else 0
        regular_all = (not per_run_signals) and (not inner) and nearly == 0
        if regular_all:
            hs = (tend - t) / S
            for q in range(nl):
                h[q] = hs
        for q in range(nl if not regular_all else 0):
            tc[q] = t
        while True:
            if regular_all:
                #@PLANT
                break
            # a lane takes its switches when it reaches them (rare: one vectorised count,
            # then a branch per lane only if some lane has one); the segment ends are then
            # computed for all lanes at once
            nsw = 0
            for q in range(nl):
                nsw += 1 if nxt[q] <= tc[q] else 0
            for q in range(nl if nsw else 0):
                if nxt[q] <= tc[q]:
                    _advance(q, tc[q], mode, ptr, path_t, path_m, pend[q])
                    nxt[q] = path_t[ptr[q]] if ptr[q] < pend[q] else math.inf
                    if lmode[q] != mode[q] and flight:
                        _load_plant(q, mode[q], A, B, F, C, Al, Bl, Fl, Ctl)
                        lmode[q] = mode[q]
                    elif lmode[q] != mode[q]:
                        _load_lane(q, mode[q], A, B, F, C, K, Phi, Gu, Ge, A21, A22, F2,
                                   B2pinv, Al, Bl, Fl, Cl, Kl, Phl, Gul, Gel, A21l, A22l,
                                   F2l, B2l)
                        lmode[q] = mode[q]
            nbusy = 0
            nreg = 0
            # a segment ends at the lane's next switch, the step's end, or (inner) the next
            # break of a signal after the lane's time (no RK4 stage straddles a jump); two
            # loops, so the usual one stays a vector loop
            if inner:
                for q in range(nl):
                    j = ib
                    while brk[j] <= tc[q]:
                        j += 1
                    te[q] = min(min(nxt[q], tend), brk[j])
            else:
                for q in range(nl):
                    te[q] = min(nxt[q], tend)
            for q in range(nl):
                tq = te[q]
                h[q] = (tq - tc[q]) / S
                nbusy += 1 if tq > tc[q] else 0
                nreg += 1 if (tc[q] == t) & (tq == tend) else 0
            if nbusy == 0:
                break
            if (not per_run_signals) and nreg == nl:
                # every lane on the regular grid (no switch inside, shared signals): the
                # forcing from the signal table, the whole RK4 in one loop over the lanes
                # (the fast path above; here after a lane's switch exactly at t)
                regular_all = True
                continue
            # B_i u per lane (generated: the regular step's own loop)
            #@PLANT_BU
            for st in range(S):
                # forcing at the three stage times of this sub-step: B_i f(t_s) + F_i g(t_s)
                # is summed in the same order on every path (zero, then the B terms, then
                # the F terms), so a lane's forcing has the same bits in either branch
                for q in range(nl):
                    md = mode[q]
                    regular = ((not per_run_signals) and tc[q] == t and te[q] == tend)
                    for sidx in range(3):
                        if h[q] == 0.0:
                            for i in range(n):
                                frc[sidx, i, q] = 0.0
                            continue
                        if regular:
                            jt = 2 * S * k + 2 * st + sidx
                            # the sub-step's end: the left limit (tab_*l: table of them;
                            # chosen per value, not as an array variable, which would count
                            # references)
                            lt = sidx == 2
                            for i in range(n):
                                v = 0.0
                                for c in range(nsig_f):
                                    if kB[i, c]:
                                        v += B[md, i, c] * (tab_fl[jt, c] if lt
                                                            else tab_f[jt, c])
                                for c in range(nsig_g):
                                    if kF[i, c]:
                                        v += F[md, i, c] * (tab_gl[jt, c] if lt
                                                            else tab_g[jt, c])
                                frc[sidx, i, q] = bu[i, q] + v
                            continue
                        # (the view of the run's parameters only here: a view is an
                        # atomic reference count on the shared array, twice)
                        prm = params[:, min(lo + q, R - 1)]
                        ts_ = tc[q] + (st + 0.5 * sidx) * h[q]
                        # a sub-step's end sees the left limit of the signals, and the last
                        # one ends exactly at the segment's end (a break may be there)
                        left = sidx == 2
                        ts_ = min(ts_, te[q]) if left else ts_
                        _eval_signals(code, consts, starts, cstarts, g0, g1, ts_, prm,
                                      sg, 0, stack, left)
                        _eval_signals(code, consts, starts, cstarts, f0, f1, ts_, prm,
                                      sf, 0, stack, left)
                        for i in range(n):
                            v = bu[i, q]
                            for j2 in range(nsig_f):
                                v += B[md, i, j2] * sf[0, j2]
                            for j2 in range(nsig_g):
                                v += F[md, i, j2] * sg[0, j2]
                            frc[sidx, i, q] = v
                # the RK4 sub-step of every lane from its forcing rows and its own h
                # (generated: the regular step's stages, one loop over the lanes; a lane
                # with h = 0 keeps its x)
                #@PLANT_SEGMENT
            for q in range(nl):
                tc[q] = te[q]
        # a switch exactly at t_{k+1} holds from t_{k+1} on (right-continuous path)
        nsw = 0
        for q in range(nl):
            nsw += 1 if nxt[q] <= tend else 0
        for q in range(nl if nsw else 0):
            if nxt[q] <= tend:
                _advance(q, tend, mode, ptr, path_t, path_m, pend[q])
                nxt[q] = path_t[ptr[q]] if ptr[q] < pend[q] else math.inf
                if lmode[q] != mode[q] and flight:
                    _load_plant(q, mode[q], A, B, F, C, Al, Bl, Fl, Ctl)
                    lmode[q] = mode[q]
                elif lmode[q] != mode[q]:
                    _load_lane(q, mode[q], A, B, F, C, K, Phi, Gu, Ge, A21, A22, F2,
                               B2pinv, Al, Bl, Fl, Cl, Kl, Phl, Gul, Gel, A21l, A22l,
                               F2l, B2l)
                    lmode[q] = mode[q]
        # ---- divergence: non-finite or beyond the bound stops the lane
        #@DIVERGE
        for q in range(nl if nbad else 0):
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
                alive[q] = False
                ndead += 1
                if q < nv:
                    status[lo + q] = 1
                    div_step[lo + q] = k + 1
                    div_state[lo + q] = bad
        for q in range(nl if ndead else 0):
            if not alive[q]:
                for i in range(n):
                    x[i, q] = 0.0
                    xh[i, q] = 0.0
                for i in range(r):
                    etah[i, q] = 0.0
    _fence()  # the record's streaming stores seen by every thread from here


def run_kernel(
    #@PARAMS
):
    """Every block of the batch (:func:`mjftc.sim.kernel.lanes.run_blocks`: as many threads
    as numba's thread count)."""
    run_blocks(_block, x0.shape[1], (
        #@ARGS
    ))
