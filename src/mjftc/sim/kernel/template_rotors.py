# ruff: noqa: F401, F821, F841
"""Template of the closed-loop kernel of the rotor vehicle (``kind = "quadrotor-rotors"``);
:mod:`mjftc.sim.kernel.codegen` completes it (the controller laws' code, the header).

Text, never imported, like :mod:`.template` (the linear plants' kernel, unchanged by this
one: a plant kind with its own template is its own structure). One run per iteration of a
``prange`` loop, scalar: the vehicle's state is small and its right-hand side is
trigonometric (no vector math library), so lanes would buy little here.

One control interval [t_k, t_k + Ts], as :func:`mjftc.sim.reference.reference_run` runs it:

1. the true mode r(t_k) and the believed one b_k (the ``[mode_information]`` path, made
   before the kernel: :func:`mjftc.model.mode_information.believed_path`);
2. y = C x(t_k) (angles and rates), then the sensors (``imu``): gyro white noise, bias
   random walk, attitude noise from the counter-based draws of (seed, run, k)
   (:mod:`.rotor_helpers`), then the delay of ``dly`` whole samples;
3. FAFE correct with b_k's matrices, the control law (eqs. (34)-(35) with b_k's B_i^+), the
   observer's prediction with b_k's Phi, Gu, Ge;
4. the allocator: [m g; u + f_bar] -> rotor speed commands, clipped (saturation flag), held;
5. the vehicle by RK4, ``S`` steps per segment, the interval cut at the true mode's switches
   and at signal breaks; rotor i's thrust and drag scaled by its effectiveness in the true
   mode.

The parameters of ``run_kernel`` and ``_run`` are the fields of
:class:`mjftc.sim.kernel.args.RotorKernelArgs`, in order.
"""

import math

import numba
import numpy as np
from numba import prange

from mjftc.model.signals import STACK
from mjftc.sim.kernel.lanes import _TINY, _eval_signals, _opts, _spow
from mjftc.sim.kernel.rotor_helpers import _allocate, _key, _normals9, _rotor_rhs

#@HEADER


@numba.njit(**_opts)
def _run(
    rr,
    #@PARAMS
):
    """Run rr of the batch, every control step."""
    p = C.shape[1]
    n = C.shape[2]
    m = Gu.shape[2]
    r = K.shape[1]
    kk = A21.shape[1]
    nz = n + r
    NP = n + 4
    nsig_g = g1 - g0
    nsig_f = f1 - f0
    stack = np.empty(STACK)
    sg = np.empty((1, max(nsig_g, 1)))
    sf3 = np.empty((3, max(nsig_f, 1)))
    x = np.empty(NP)
    xs = np.empty(NP)
    kst = np.empty((4, NP))
    gst = np.zeros((3, max(r, 1)))
    xh = np.empty(n)
    eta = np.empty(r)
    for i in range(n):
        x[i] = x0[i, rr]
        xh[i] = xhat0[i, rr]
    for i in range(4):
        x[n + i] = w_hover
    for i in range(r):
        eta[i] = ghat0[i, rr]
    y = np.empty(p)
    ey = np.empty(p)
    gh = np.empty(r)
    sv = np.empty(r)
    u = np.zeros(m)
    uf = np.empty(m)
    fk = np.zeros(m)
    gk = np.zeros(r)
    z = np.empty(nz)
    ades = np.empty(kk)
    cmd = np.empty(4)
    ybuf = np.zeros((dly + 1, p))
    nrm = np.empty(10)
    bias = np.zeros(3)
    key = _key(seed, runs[rr])
    prm = params[:, rr]
    ptr = path_off[rr] + 1
    pend = path_off[rr + 1]
    mode = path_m[path_off[rr]]
    bptr = bpath_off[rr] + 1
    bend = bpath_off[rr + 1]
    bmode = bpath_m[bpath_off[rr]]
    status[rr] = 0
    div_step[rr] = -1
    div_state[rr] = -1
    ib = 0
    rec = 0
    nrec = o_x.shape[0]
    for k in range(nsteps + 1):
        t = k * Ts
        # ---- signals: g(t_k) for the record; f averaged over the coming interval (Simpson)
        if per_run_signals:
            _eval_signals(code, consts, starts, cstarts, g0, g1, t, prm, sg, 0, stack)
            _eval_signals(code, consts, starts, cstarts, f0, f1, t, prm, sf3, 0, stack)
            _eval_signals(code, consts, starts, cstarts, f0, f1, t + 0.5 * Ts, prm, sf3, 1,
                          stack)
            _eval_signals(code, consts, starts, cstarts, f0, f1, t + Ts, prm, sf3, 2, stack,
                          True)
            for c in range(nsig_g):
                gk[c] = sg[0, c]
            for c in range(nsig_f):
                fk[c] = (sf3[0, c] + 4.0 * sf3[1, c] + sf3[2, c]) / 6.0
        else:
            base = 2 * S * k
            for c in range(nsig_g):
                gk[c] = tab_g[base, c]
            for c in range(nsig_f):
                fk[c] = (tab_f[base, c] + 4.0 * tab_f[base + S, c]
                         + tab_fl[base + 2 * S, c]) / 6.0
        # ---- 1. the true and the believed mode at t_k (right-continuous paths)
        while ptr < pend and path_t[ptr] <= t:
            mode = path_m[ptr]
            ptr += 1
        while bptr < bend and bpath_t[bptr] <= t:
            bmode = bpath_m[bptr]
            bptr += 1
        b = bmode
        # ---- 2. measurement, sensors, delay
        for a in range(p):
            v = 0.0
            for j in range(n):
                v += C[mode, a, j] * x[j]
            y[a] = v
        if imu:
            _normals9(key, k, nrm)
            for c in range(3):
                y[3 + c] = y[3 + c] + (sig_g * nrm[c] + bias[c])
                y[c] = y[c] + sig_a * nrm[6 + c]
                bias[c] = bias[c] + walk * nrm[3 + c]
        slot = k % (dly + 1)
        for a in range(p):
            ybuf[slot, a] = y[a]
        seen = max(k - dly, 0) % (dly + 1)
        # ---- 3. FAFE correct with the believed mode's matrices (eq. (28) integrated)
        for a in range(p):
            v = 0.0
            for j in range(n):
                v += C[b, a, j] * xh[j]
            ey[a] = ybuf[seen, a] - v
        for i in range(r):
            v = 0.0
            for j in range(p):
                v += K[b, i, j] * ey[j]
            sv[i] = v
            if k == 0:
                eta[i] = eta[i] - zeta * sv[i]
            gh[i] = eta[i] + zeta * sv[i]
        # the control law's desired acceleration per axis (the law's own code), then u
        #@CONTROL
        for a in range(kk):
            v = 0.0
            for j in range(kk):
                v += A21[b, a, j] * xh[j]
            for j in range(kk):
                v += A22[b, a, j] * xh[kk + j]
            for j in range(r):
                v += F2[b, a, j] * gh[j]
            ades[a] = ades[a] - v
        for c in range(m):
            v = 0.0
            for a in range(kk):
                v += B2pinv[b, c, a] * ades[a]
            u[c] = v - fk[c]
            uf[c] = u[c] + fk[c]
        # ---- 4. the allocator: [m g; u + f_bar] -> commands, clipped
        sat = _allocate(thrust, uf, Minv, kF, w_min, w_max, cmd)
        # ---- record (time, component, run)
        if k % rec_every == 0:
            o_mode[rec, rr] = mode
            o_bel[rec, rr] = b
            o_sat[rec, rr] = 1 if sat else 0
            for i in range(NP):
                o_x[rec, i, rr] = x[i]
            for i in range(n):
                o_xhat[rec, i, rr] = xh[i]
            for i in range(r):
                o_g[rec, i, rr] = gk[i]
                o_ghat[rec, i, rr] = gh[i]
            for i in range(m):
                o_u[rec, i, rr] = u[i]
            for i in range(4):
                o_cmd[rec, i, rr] = cmd[i]
            rec += 1
        if k == nsteps:
            break
        # ---- observer prediction z = Phi z + Gu (u + f) + Ge e_y, believed mode
        for i in range(nz):
            v = 0.0
            for j in range(n):
                v += Phi[b, i, j] * xh[j]
            for j in range(r):
                v += Phi[b, i, n + j] * eta[j]
            for j in range(m):
                v += Gu[b, i, j] * uf[j]
            for j in range(p):
                v += Ge[b, i, j] * ey[j]
            z[i] = v
        for i in range(n):
            xh[i] = z[i]
        for i in range(r):
            eta[i] = z[n + i]
        # ---- 5. the vehicle over [t, t + Ts], cut at the true switches and signal breaks
        tend = (k + 1) * Ts
        while brk[ib] <= t:
            ib += 1
        tc = t
        while True:
            while ptr < pend and path_t[ptr] <= tc:
                mode = path_m[ptr]
                ptr += 1
            nxt = path_t[ptr] if ptr < pend else math.inf
            j = ib
            while brk[j] <= tc:
                j += 1
            te = min(min(nxt, tend), brk[j])
            if not te > tc:
                break
            h = (te - tc) / S
            regular = (not per_run_signals) and tc == t and te == tend
            for st in range(S):
                ts_ = tc + st * h
                t_end = te if st == S - 1 else min(tc + (st + 1) * h, te)
                for sidx in range(3):
                    if regular:
                        jt = 2 * S * k + 2 * st + sidx
                        for c in range(nsig_g):
                            gst[sidx, c] = tab_gl[jt, c] if sidx == 2 else tab_g[jt, c]
                    else:
                        tt = ts_ if sidx == 0 else (ts_ + 0.5 * h if sidx == 1 else t_end)
                        _eval_signals(code, consts, starts, cstarts, g0, g1, tt, prm, sg, 0,
                                      stack, sidx == 2)
                        for c in range(nsig_g):
                            gst[sidx, c] = sg[0, c]
                em = eff[mode]
                _rotor_rhs(x, cmd, gst[0], em, pos, spins, kF, kM, J, tau_m, kst[0])
                for i in range(NP):
                    xs[i] = x[i] + 0.5 * h * kst[0, i]
                _rotor_rhs(xs, cmd, gst[1], em, pos, spins, kF, kM, J, tau_m, kst[1])
                for i in range(NP):
                    xs[i] = x[i] + 0.5 * h * kst[1, i]
                _rotor_rhs(xs, cmd, gst[1], em, pos, spins, kF, kM, J, tau_m, kst[2])
                for i in range(NP):
                    xs[i] = x[i] + h * kst[2, i]
                _rotor_rhs(xs, cmd, gst[2], em, pos, spins, kF, kM, J, tau_m, kst[3])
                for i in range(NP):
                    x[i] = x[i] + (h / 6.0) * (kst[0, i] + 2.0 * kst[1, i] + 2.0 * kst[2, i]
                                               + kst[3, i])
            tc = te
        # a switch exactly at t_{k+1} holds from t_{k+1} on: taken at the next sample
        # ---- divergence: the reference loop's order (x and xhat, eta, rotor speeds)
        bad = -1
        for i in range(n):
            if not (abs(x[i]) <= bound and abs(xh[i]) <= bound):
                bad = i
                break
        if bad < 0:
            for i in range(r):
                if not abs(eta[i]) <= bound:
                    bad = n + i
                    break
        if bad < 0:
            for i in range(n, NP):
                if not abs(x[i]) <= bound:
                    bad = i + r
                    break
        if bad >= 0:
            status[rr] = 1
            div_step[rr] = k + 1
            div_state[rr] = bad
            break
    for q in range(rec, nrec):
        o_mode[q, rr] = 0
        o_bel[q, rr] = 0
        o_sat[q, rr] = 0
        for i in range(NP):
            o_x[q, i, rr] = 0.0
        for i in range(n):
            o_xhat[q, i, rr] = 0.0
        for i in range(r):
            o_g[q, i, rr] = 0.0
            o_ghat[q, i, rr] = 0.0
        for i in range(m):
            o_u[q, i, rr] = 0.0
        for i in range(4):
            o_cmd[q, i, rr] = 0.0


@numba.njit(parallel=True, **_opts)
def run_kernel(
    #@PARAMS
):
    R = x0.shape[1]
    for rr in prange(R):
        _run(
            rr,
            #@ARGS
        )
