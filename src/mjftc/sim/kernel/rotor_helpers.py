"""Numba helpers of the rotor vehicle's kernel (:mod:`.template_rotors`): the counter-based
sensor draws and the vehicle's right-hand side and allocator, scalar, per run.

The draws are the numba twin of :func:`mjftc.model.sensors.counter_normals` (same key, same
counters, same Box-Muller; tested to agree): normal j of sample k depends on (seed, run, k,
j) only, so a run's noise does not depend on the chunk, the worker or the batch it runs in.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from .lanes import _opts

_G = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)
_ONE = np.uint64(1)
_TWO = np.uint64(2)
_TWO_PI = 2.0 * math.pi
_SCALE = 2.0 ** -53


@numba.njit(inline="always", **_opts)
def _splitmix(z):
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@numba.njit(**_opts)
def _key(seed, run):
    """The run's key, :func:`mjftc.model.sensors.counter_key` (seed, run >= 0)."""
    s = np.uint64(seed)
    return _splitmix(_splitmix(s + _G) + (np.uint64(run) + _ONE) * _G)


@numba.njit(**_opts)
def _normals9(key, k, out):
    """out[0..9] = the 10 Box-Muller normals of sample k (the first 9 are used)."""
    base = np.uint64(5) * np.uint64(k)
    for j in range(5):
        c = base + np.uint64(j)
        a = _splitmix(key + (_TWO * c + _ONE) * _G)
        b = _splitmix(key + (_TWO * c + _TWO) * _G)
        ua = (float(a >> _S11) + 0.5) * _SCALE
        ub = (float(b >> _S11) + 0.5) * _SCALE
        rad = math.sqrt(-2.0 * math.log(ua))
        ang = _TWO_PI * ub
        out[2 * j] = rad * math.cos(ang)
        out[2 * j + 1] = rad * math.sin(ang)


@numba.njit(**_opts)
def _rotor_rhs(xp, cmd, g, e, pos, spins, kF, kM, J, tau_m, out):
    """xp' of :meth:`mjftc.model.plants.rotors.RotorVehicle.rhs` (same equations and order):
    Euler kinematics (inverse of eq. (6)), J w' = tau - w x J w (eq. (8)), rotor thrust and
    drag k_F e_i w_i^2, k_M e_i w_i^2, first-order motors toward the held commands."""
    phi = xp[0]
    th = xp[1]
    p = xp[3]
    q = xp[4]
    r = xp[5]
    sph = math.sin(phi)
    cph = math.cos(phi)
    qr = q * sph + r * cph
    t0 = 0.0
    t1 = 0.0
    t2 = 0.0
    for i in range(4):
        w = xp[6 + i]
        ti = kF * e[i] * w * w
        t0 += pos[i, 1] * ti
        t1 += pos[i, 0] * ti
        t2 += spins[i] * (kM * e[i] * w * w)
    tau0 = t0 + g[0]
    tau1 = -t1 + g[1]
    tau2 = t2 + g[2]
    out[0] = p + qr * math.tan(th)
    out[1] = q * cph - r * sph
    out[2] = qr / math.cos(th)
    out[3] = (tau0 - q * r * (J[2] - J[1])) / J[0]
    out[4] = (tau1 - p * r * (J[0] - J[2])) / J[1]
    out[5] = (tau2 - p * q * (J[1] - J[0])) / J[2]
    for i in range(4):
        out[6 + i] = (cmd[i] - xp[6 + i]) / tau_m


@numba.njit(**_opts)
def _allocate(thrust, v, Minv, kF, w_min, w_max, cmd):
    """Rotor speed commands for [thrust; v] through the healthy allocator M^-1, clipped to
    [w_min, w_max] (:class:`mjftc.model.plants.allocation.Allocator`); True if clipped."""
    sat = False
    lo = kF * w_min * w_min
    hi = kF * w_max * w_max
    for i in range(4):
        t = Minv[i, 0] * thrust
        for j in range(3):
            t += Minv[i, 1 + j] * v[j]
        w = math.sqrt(max(t, 0.0) / kF)
        cmd[i] = min(max(w, w_min), w_max)
        sat = sat or (t < lo) or (t > hi)
    return sat
