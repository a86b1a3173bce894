"""Control laws: the kernel's first input against a numpy transcription of the laws (control/)."""

import numpy as np
import pytest

from mjftc.api import switch_law
from mjftc.scenario.assemble import build_problem
from mjftc.sim.engine import simulate_problem


def sig(z, a):
    return np.sign(z) * np.abs(z) ** a


def reference_u(pb, xh, gh, f):
    c, so = pb.scenario.controller, pb.second_order
    k = so.k
    x1, x2 = xh[:k], xh[k:]
    z1 = x1 - pb.xd
    z1d = x2
    if c.law == "pd":
        ades = -c.kp * z1 - c.kd * z1d
    elif c.law == "smc":
        s = z1d + c.c * z1
        ades = -c.c * z1d - c.epsilon * s - c.eta * np.clip(s / c.boundary_layer, -1, 1)
    else:
        z2 = z1d + c.chi * z1
        pq = c.p / c.q
        gam = c.gamma if c.law == "nftsm" else 2.0
        ki = 1.0 / np.asarray(c.k1) if c.law == "nftsm" else 0.0
        s = z1 + ki * sig(z1, gam) + (1 / np.asarray(c.k2)) * sig(z2, pq)
        reg = (z2**2 + c.z2_floor**2) ** ((1 - pq) / 2)
        core = sig(z2, 2 - pq) - c.chi * z1 * reg
        fast = 1 + gam * ki * np.abs(z1) ** (gam - 1)
        v = -(np.asarray(c.k2) / pq) * (core * fast + reg * (
            c.epsilon * s + c.eta * np.clip(s / c.boundary_layer, -1, 1)))
        ades = v - c.chi * z1d
    i = 0
    rhs = ades - so.A21[i] @ x1 - so.A22[i] @ x2 - so.F2[i] @ gh
    return so.B2pinv[i] @ rhs - f


@pytest.mark.parametrize("law", ["nftsm", "ntsm", "smc", "pd"])
@pytest.mark.parametrize("z2zero", [False, True])
def test_first_input_matches_transcription(paper, law, z2zero):
    sc = paper.model_copy(deep=True)
    sc.controller = switch_law(sc.controller, "controller", law)
    if law != "pd":
        sc.controller.eta = 0.3
    if law in ("nftsm", "ntsm"):
        sc.controller.chi = 0.5
    sc.initial.xhat = [0.1, -0.3, 0.2] + ([0.0, 0.0, 0.0] if z2zero else [0.4, -0.2, 0.05])
    sc.initial.ghat = [0.1, 0.2, -0.1]
    pb = build_problem(sc)
    res = simulate_problem(pb, seed=1, runs=1)
    Ts = pb.Ts
    fk = np.array([(pb.signals.evaluate("f", [t])[0]) for t in (0, Ts / 2, Ts)])
    f = (fk[0] + 4 * fk[1] + fk[2]) / 6
    u_ref = reference_u(pb, np.array(sc.initial.xhat), np.array(sc.initial.ghat), f)
    assert np.all(np.isfinite(res.u[0, 0]))
    np.testing.assert_allclose(res.u[0, 0], u_ref, rtol=1e-12, atol=1e-14)


def test_nftsm_bounded_near_z2_zero(paper):
    """u stays bounded as z2 -> 0 (NOTES item 6): the NFTSM form used has no negative power."""
    sc = paper.model_copy(deep=True)
    sc.controller.chi = 0.5
    peaks = []
    for z2 in (1e-2, 1e-6, 1e-12, 0.0):
        sc.initial.xhat = [0.1, -0.1, 0.1, z2 - 0.05, z2 + 0.05, z2 - 0.05]
        sc.initial.ghat = [0.0, 0.0, 0.0]
        pb = build_problem(sc)
        peaks.append(np.max(np.abs(simulate_problem(pb, seed=1, runs=1).u[0, 0])))
    assert np.all(np.isfinite(peaks)) and max(peaks) < 10 * min(peaks) + 1
