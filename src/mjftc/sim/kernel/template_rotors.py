# ruff: noqa: F401, F821, F841
"""Template of the closed-loop kernel of the rotor vehicle (``kind = "quadrotor-rotors"``);
:mod:`mjftc.sim.kernel.codegen` completes it (:func:`~.codegen._rotor_kernel_source`).

Text, never imported, like :mod:`.template` (the linear kinds' kernel: a plant kind with its
own template is its own structure). The same layout:
blocks of ``LANES`` runs, every per-lane quantity a row of the work array ``W`` (the linear
kernel's rows and the vehicle's, :func:`~.codegen.rotor_rows`), the flight computer's
matrices lane-major in ``ML`` for the mode the lane's computer *believes* (reloaded when the
believed mode changes), the vehicle's rotor effectiveness for its *true* mode. The hot
parts are single loops over the lanes with no library call (trigonometry, logarithm and
square roots by plain arithmetic, :mod:`.rotor_helpers`, :mod:`.lanes`), so they vectorise.

One control interval [t_k, t_k + Ts], as :func:`mjftc.sim.reference.reference_run` runs it:

1. each lane's true mode r(t_k) and believed mode b_k (the ``[mode_information]`` path made
   before the kernel, :func:`mjftc.model.mode_information.believed_path`);
2. y = C x(t_k), then the sensors (``imu``): gyro white noise, bias random walk, attitude
   noise from the counter-based draws of (seed, run, k) (:mod:`.draws`,
   :mod:`mjftc.model.sensors`), then the delay of ``dly`` whole samples;
3. the observer's correction with b_k's matrices, the control law (eqs. (34)-(35), b_k's
   B_i^+), the observer's prediction (the components' code);
4. the allocator: [m g; u + f_bar] -> rotor speed commands, clipped (saturation flag), held;
5. the vehicle by RK4, ``S`` steps per segment, each lane's interval cut at its true mode's
   switches and at signal breaks; rotor i's thrust and drag scaled by its effectiveness in
   the true mode.

The parameters of ``run_kernel`` and ``_block`` are the fields of
:class:`mjftc.sim.kernel.args.RotorKernelArgs`, in order.
"""

import math

import numba
import numpy as np

from mjftc.model.signals import STACK
from mjftc.sim.kernel.draws import _delay_push, _imu_errors
from mjftc.sim.kernel.lanes import (
    _TINY,
    LANES,
    _advance,
    _eval_signals,
    _load_lane,
    _opts,
    _slog,
    _spow,
    run_blocks,
)
from mjftc.sim.kernel.rotor_helpers import _key, _load_true, _rhs_lane

#@HEADER

# rows of the RK4 stage's scratch SK (lane-major, L lanes a row): the nine state inputs of
# the right-hand side (phi, theta, p, q, r, then the four rotor speeds), g, the rotor
# commands, the effectiveness, the ten derivatives
SK_G = 9
SK_CMD = 12
SK_EFF = 16
SK_D = 20
SK_ROWS = 30
#: where the body rates and the angles are in the vehicle's y = (phi, theta, psi, p, q, r)
IMU_RATE = np.array([3, 4, 5])
IMU_ANG = np.array([0, 1, 2])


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
    gh = W2[O_GH:O_GH + r]
    etah = W2[O_ETAH:O_ETAH + r]
    u = W2[O_U:O_U + m]
    fk = W2[O_FK:O_FK + m]
    gk = W2[O_GK:O_GK + r]
    tc = W2[O_TC]
    te = W2[O_TE]
    h = W2[O_H]
    nxt = W2[O_NXT]
    rx = W2[O_RX:O_RX + 4]
    cmd = W2[O_CMD:O_CMD + 4]
    ym = W2[O_YM:O_YM + p]
    bias = W2[O_BIAS:O_BIAS + 3]
    satf = W2[O_SATF]
    effl = W2[O_EFF:O_EFF + 4]
    ybuf = np.zeros((dly + 1, p, L))
    nrm = np.zeros((10, L))
    kst = np.zeros((4, n + 4, L))
    SK = np.zeros(SK_ROWS * L)
    gst = np.zeros((S, 3, max(r, 3), L))
    Ctl = np.zeros((p, n, L))
    keys = np.empty(L, np.uint64)
    mode = np.empty(L, np.int64)
    ptr = np.empty(L, np.int64)
    pend = np.empty(L, np.int64)
    bmode = np.empty(L, np.int64)
    bptr = np.empty(L, np.int64)
    bend = np.empty(L, np.int64)
    alive = np.ones(L, np.bool_)
    okv = np.empty(L, np.bool_)
    badf = np.zeros(L)
    ib = 0
    sg = np.empty((1, max(nsig_g, 1)))
    sf3 = np.empty((3, max(nsig_f, 1)))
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
    # the vehicle's numbers, hoisted (positions, spins, inertia)
    geo = (pos[0, 0], pos[1, 0], pos[2, 0], pos[3, 0], pos[0, 1], pos[1, 1], pos[2, 1],
           pos[3, 1], spins[0], spins[1], spins[2], spins[3], J[0], J[1], J[2], tau_m)
    tlo = kF * w_min * w_min
    thi = kF * w_max * w_max
    for q in range(nl):
        rr = min(lo + q, R - 1)
        for i in range(n):
            x[i, q] = x0[i, rr]
            xh[i, q] = xhat0[i, rr]
        for i in range(4):
            rx[i, q] = w_hover
        for i in range(r):
            etah[i, q] = ghat0[i, rr]
        keys[q] = _key(seed, runs[rr])
        mode[q] = path_m[path_off[rr]]
        ptr[q] = path_off[rr] + 1
        pend[q] = path_off[rr + 1]
        bmode[q] = bpath_m[bpath_off[rr]]
        bptr[q] = bpath_off[rr] + 1
        bend[q] = bpath_off[rr + 1]
        _load_lane(q, bmode[q], A, B, F, C, K, Phi, Gu, Ge, A21, A22, F2, B2pinv,
                   Al, Bl, Fl, Cl, Kl, Phl, Gul, Gel, A21l, A22l, F2l, B2l)
        _load_true(q, mode[q], eff, C, effl, Ctl)
    for q in range(nv):
        status[lo + q] = 0
        div_step[lo + q] = -1
        div_state[lo + q] = -1
    ndead = 0
    rec = 0
    for k in range(nsteps + 1):
        t = k * Ts
        # ---- signals: g(t_k) for the record; f averaged over the coming interval (Simpson)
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
                    gk[c, q] = v
            for c in range(nsig_f):
                v = (tab_f[base, c] + 4.0 * tab_f[base + S, c]
                     + tab_fl[base + 2 * S, c]) / 6.0
                for q in range(nl):
                    fk[c, q] = v
        # ---- 1. the true and the believed mode at t_k (right-continuous paths; rare
        # switches: a vectorised count, then a branch per lane only if some lane has one)
        nsw = 0
        for q in range(nl):
            nsw += 1 if (ptr[q] < pend[q] and path_t[ptr[q]] <= t) else 0
            nsw += 1 if (bptr[q] < bend[q] and bpath_t[bptr[q]] <= t) else 0
        for q in range(nl if nsw else 0):
            md = mode[q]
            _advance(q, t, mode, ptr, path_t, path_m, pend[q])
            if mode[q] != md:
                _load_true(q, mode[q], eff, C, effl, Ctl)
            bm = bmode[q]
            _advance(q, t, bmode, bptr, bpath_t, bpath_m, bend[q])
            if bmode[q] != bm:
                _load_lane(q, bmode[q], A, B, F, C, K, Phi, Gu, Ge, A21, A22, F2, B2pinv,
                           Al, Bl, Fl, Cl, Kl, Phl, Gul, Gel, A21l, A22l, F2l, B2l)
        # ---- 2. y = C x(t_k) (the true mode's C), the sensors, the delay
        #@MEASURE
        if imu:
            _imu_errors(keys, k, nl, nrm, ym, bias, IMU_RATE, IMU_ANG, sig_g, walk, sig_a)
        seen = _delay_push(ybuf, ym, k, dly, nl)
        # ---- 3. the observer's correction (believed mode), the control law's errors
        kz = k == 0
        #@CORRECT
        #@CONTROL
        # ---- 4. the allocator: [m g; u + f_bar] -> rotor speed commands, clipped
        for q in range(nl):
            v0 = W[(O_UF + 0) * L + q]
            v1 = W[(O_UF + 1) * L + q]
            v2 = W[(O_UF + 2) * L + q]
            sat = False
            for i in range(4):
                ti = Minv[i, 0] * thrust
                ti += Minv[i, 1] * v0
                ti += Minv[i, 2] * v1
                ti += Minv[i, 3] * v2
                wq = math.sqrt(max(ti, 0.0) / kF)
                cmd[i, q] = min(max(wq, w_min), w_max) if clip else wq
                sat = sat | (ti < tlo) | (ti > thi)
            satf[q] = 1.0 if sat else 0.0
        if not lag:  # plant.motor_lag = false: the rotor speeds are the commands at once
            for i in range(4):
                for q in range(nl):
                    rx[i, q] = cmd[i, q]
        # ---- record, (time, component, run)
        if k % rec_every == 0:
            for q in range(nv):
                o_mode[rec, lo + q] = mode[q]
                o_bel[rec, lo + q] = bmode[q]
                o_sat[rec, lo + q] = 1 if satf[q] != 0.0 else 0
            for i in range(n):
                for q in range(nv):
                    o_x[rec, i, lo + q] = x[i, q]
                for q in range(nv):
                    o_xhat[rec, i, lo + q] = xh[i, q]
            for i in range(4):
                for q in range(nv):
                    o_x[rec, n + i, lo + q] = rx[i, q]
                for q in range(nv):
                    o_cmd[rec, i, lo + q] = cmd[i, q]
            for i in range(r):
                for q in range(nv):
                    o_g[rec, i, lo + q] = gk[i, q]
                for q in range(nv):
                    o_ghat[rec, i, lo + q] = gh[i, q]
            for i in range(m):
                for q in range(nv):
                    o_u[rec, i, lo + q] = u[i, q]
            rec += 1
        if k == nsteps:
            break
        # ---- the observer's prediction (believed mode)
        #@OBSERVER
        # ---- 5. the vehicle over [t, t + Ts], each lane cut at its switches and at breaks
        tend = (k + 1) * Ts
        while brk[ib] <= t:
            ib += 1
        inner = brk[ib] < tend
        for q in range(nl):
            tc[q] = t
        while True:
            nsw = 0
            for q in range(nl):
                nsw += 1 if (ptr[q] < pend[q] and path_t[ptr[q]] <= tc[q]) else 0
            for q in range(nl if nsw else 0):
                md = mode[q]
                _advance(q, tc[q], mode, ptr, path_t, path_m, pend[q])
                if mode[q] != md:
                    _load_true(q, mode[q], eff, C, effl, Ctl)
            for q in range(nl):
                nxt[q] = path_t[ptr[q]] if ptr[q] < pend[q] else math.inf
            if inner:
                for q in range(nl):
                    j = ib
                    while brk[j] <= tc[q]:
                        j += 1
                    te[q] = min(min(nxt[q], tend), brk[j])
            else:
                for q in range(nl):
                    te[q] = min(nxt[q], tend)
            nbusy = 0
            nreg = 0
            for q in range(nl):
                tq = te[q]
                h[q] = (tq - tc[q]) / S if tq > tc[q] else 0.0
                nbusy += 1 if tq > tc[q] else 0
                nreg += 1 if (tc[q] == t) & (tq == tend) else 0
            if nbusy == 0:
                break
            # g at each sub-step's three stage times (a step's end: the left limit)
            if (not per_run_signals) and nreg == nl:
                for st in range(S):
                    for sidx in range(3):
                        jt = 2 * S * k + 2 * st + sidx
                        for c in range(nsig_g):
                            v = tab_gl[jt, c] if sidx == 2 else tab_g[jt, c]
                            for q in range(nl):
                                gst[st, sidx, c, q] = v
            else:
                for q in range(nl):
                    regular = (not per_run_signals) and tc[q] == t and te[q] == tend
                    prm = params[:, min(lo + q, R - 1)]
                    for st in range(S):
                        ts_ = tc[q] + st * h[q]
                        t_end = te[q] if st == S - 1 else min(tc[q] + (st + 1) * h[q], te[q])
                        for sidx in range(3):
                            if h[q] == 0.0:
                                for c in range(nsig_g):
                                    gst[st, sidx, c, q] = 0.0
                            elif regular:
                                jt = 2 * S * k + 2 * st + sidx
                                for c in range(nsig_g):
                                    gst[st, sidx, c, q] = (tab_gl[jt, c] if sidx == 2
                                                           else tab_g[jt, c])
                            else:
                                tt = ts_ if sidx == 0 else (ts_ + 0.5 * h[q] if sidx == 1
                                                            else t_end)
                                _eval_signals(code, consts, starts, cstarts, g0, g1, tt, prm,
                                              sg, 0, stack, sidx == 2)
                                for c in range(nsig_g):
                                    gst[st, sidx, c, q] = sg[0, c]
            for st in range(S):
                # RK4 sub-step: one loop over the lanes per stage (one copy of the
                # right-hand side in the code: a quarter of the compile time of four). The
                # stage's inputs are first copied into rows of the flat scratch ``SK`` and its
                # derivatives read back from there: the right-hand side's loop then touches
                # one array at fixed offsets, which LLVM vectorises (over x, rx, kst, cmd,
                # effl and gst it needed more run-time alias checks than it makes, and ran
                # scalar: 43 -> 15 ns per lane and call, measured); the same arithmetic
                for i in range(4):
                    for q in range(nl):
                        SK[(SK_CMD + i) * L + q] = cmd[i, q]
                        SK[(SK_EFF + i) * L + q] = effl[i, q]
                for stage in range(4):
                    sidx = 0 if stage == 0 else (1 if stage < 3 else 2)
                    cst = 0.0 if stage == 0 else (0.5 if stage < 3 else 1.0)
                    prev = max(stage - 1, 0)
                    for j in range(5):  # phi, theta, p, q, r (psi is no input)
                        i = j if j < 2 else j + 1
                        if stage == 0:
                            for q in range(nl):
                                SK[j * L + q] = x[i, q]
                        else:
                            for q in range(nl):
                                SK[j * L + q] = x[i, q] + (cst * h[q]) * kst[prev, i, q]
                    for i in range(4):  # the rotor speeds
                        if stage == 0:
                            for q in range(nl):
                                SK[(5 + i) * L + q] = rx[i, q]
                        else:
                            for q in range(nl):
                                SK[(5 + i) * L + q] = (rx[i, q]
                                                       + (cst * h[q]) * kst[prev, 6 + i, q])
                    for c in range(3):
                        for q in range(nl):
                            SK[(SK_G + c) * L + q] = gst[st, sidx, c, q]
                    for q in range(nl):
                        e0 = SK[(SK_EFF + 0) * L + q]
                        e1 = SK[(SK_EFF + 1) * L + q]
                        e2 = SK[(SK_EFF + 2) * L + q]
                        e3 = SK[(SK_EFF + 3) * L + q]
                        (d0, d1, d2, d3, d4, d5, d6, d7, d8, d9) = _rhs_lane(
                            SK[0 * L + q], SK[1 * L + q], SK[2 * L + q], SK[3 * L + q],
                            SK[4 * L + q], SK[5 * L + q], SK[6 * L + q], SK[7 * L + q],
                            SK[8 * L + q], SK[(SK_CMD + 0) * L + q],
                            SK[(SK_CMD + 1) * L + q], SK[(SK_CMD + 2) * L + q],
                            SK[(SK_CMD + 3) * L + q], SK[(SK_G + 0) * L + q],
                            SK[(SK_G + 1) * L + q], SK[(SK_G + 2) * L + q],
                            kF * e0, kF * e1, kF * e2, kF * e3, kM * e0, kM * e1, kM * e2,
                            kM * e3, geo, nonlin)
                        SK[(SK_D + 0) * L + q] = d0
                        SK[(SK_D + 1) * L + q] = d1
                        SK[(SK_D + 2) * L + q] = d2
                        SK[(SK_D + 3) * L + q] = d3
                        SK[(SK_D + 4) * L + q] = d4
                        SK[(SK_D + 5) * L + q] = d5
                        SK[(SK_D + 6) * L + q] = d6
                        SK[(SK_D + 7) * L + q] = d7
                        SK[(SK_D + 8) * L + q] = d8
                        SK[(SK_D + 9) * L + q] = d9
                    for i in range(10):
                        for q in range(nl):
                            kst[stage, i, q] = SK[(SK_D + i) * L + q]
                for i in range(n):
                    for q in range(nl):
                        x[i, q] = x[i, q] + (h[q] / 6.0) * (kst[0, i, q] + 2.0 * kst[1, i, q]
                                                            + 2.0 * kst[2, i, q] + kst[3, i, q])
                for i in range(4):
                    for q in range(nl):
                        rx[i, q] = rx[i, q] + (h[q] / 6.0) * (
                            kst[0, n + i, q] + 2.0 * kst[1, n + i, q]
                            + 2.0 * kst[2, n + i, q] + kst[3, n + i, q])
            for q in range(nl):
                tc[q] = te[q]
        # a switch exactly at t_{k+1} is taken at the next sample (right-continuous path)
        # ---- divergence: the reference loop's order (x and xhat, eta, rotor speeds)
        # the count of out-of-bound (or NaN) components per lane, a float row accumulated
        # one component at a time: lane loops that vectorise (a per-lane loop over the
        # components with a boolean did not: 16 -> 8 ns per lane and step, measured); a
        # lane is bad iff some component is, as before
        for q in range(nl):
            badf[q] = 0.0
        for i in range(n):
            for q in range(nl):
                badf[q] += ((0.0 if abs(x[i, q]) <= bound else 1.0)
                            + (0.0 if abs(xh[i, q]) <= bound else 1.0))
        for i in range(r):
            for q in range(nl):
                badf[q] += 0.0 if abs(etah[i, q]) <= bound else 1.0
        for i in range(4):
            for q in range(nl):
                badf[q] += 0.0 if abs(rx[i, q]) <= bound else 1.0
        nbad = 0
        for q in range(nl):
            okv[q] = badf[q] == 0.0
            nbad += 1 if okv[q] < alive[q] else 0  # not ok on a live lane, branch-free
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
                if bad < 0:
                    for i in range(4):
                        if not abs(rx[i, q]) <= bound:
                            bad = n + r + i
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
                for i in range(4):
                    rx[i, q] = 0.0


def run_kernel(
    #@PARAMS
):
    """Every block of the batch (:func:`mjftc.sim.kernel.lanes.run_blocks`: as many threads
    as numba's thread count)."""
    run_blocks(_block, x0.shape[1], (
        #@ARGS
    ))
