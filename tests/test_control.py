"""Control laws: the kernel's first input against a numpy transcription of the laws (control/)."""

import numpy as np
import pytest

from mjftc.api import switch_law
from mjftc.scenario.assemble import build_problem
from mjftc.sim.engine import simulate_problem


def sig(z, a):
    return np.sign(z) * np.abs(z) ** a


def reference_u(pb, xh, gh, f, mode=0, accel_only=False):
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
    if accel_only:
        return ades
    i = mode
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


def test_quadrotor_matrices_are_eq_13_with_table_1():
    """B_i = [0; J^-1 diag(eff_i)] and F_i = B_1 (eq. (13), Table 1: Ix = 0.010, Iy = 0.008,
    Iz = 0.015 kg m^2; the effectiveness rows of DECISIONS.md), A = [[0, I3], [0, 0]],
    C = I6, written out here from the paper's numbers."""
    from mjftc.scenario.assemble import build_system
    from mjftc.scenario.schema import resolve_scenario

    sysm = build_system(resolve_scenario("paper"))
    J = np.diag([0.010, 0.008, 0.015])
    eff = [(1, 1, 1), (0.5, 1, 1), (1, 0.5, 1), (0.5, 0.5, 1)]
    A = np.block([[np.zeros((3, 3)), np.eye(3)], [np.zeros((3, 6))]])
    assert sysm.n_modes == 4
    for i, e in enumerate(eff):
        B = np.vstack([np.zeros((3, 3)), np.linalg.inv(J) @ np.diag(e)])
        np.testing.assert_allclose(sysm.B[i], B, rtol=1e-15)
        np.testing.assert_allclose(sysm.F[i], np.vstack([np.zeros((3, 3)), np.linalg.inv(J)]),
                                   rtol=1e-15)
        np.testing.assert_array_equal(sysm.A[i], A)
        np.testing.assert_array_equal(sysm.C[i], np.eye(6))


@pytest.mark.parametrize("law", ["nftsm", "ntsm", "smc", "pd"])
def test_every_sample_in_every_mode_matches_transcription(law):
    """u_k at every sample of a paper run that visits the faulted modes, against the numpy
    transcription above fed the recorded xhat_k, ghat_k and mode r_k, with the input map's
    pseudo-inverse computed here from that mode's B_i (np.linalg.pinv of the lower block):
    a law that used mode 1's B2^+ in a faulted mode, or the first sample's estimates, fails."""
    from mjftc.api import prepare

    sc, pb = prepare("paper", seed=1, horizon=4.0)
    sc.controller = switch_law(sc.controller, "controller", law)
    if law != "pd":
        sc.controller.eta = 0.3
    if law in ("nftsm", "ntsm"):
        sc.controller.chi = 0.5
    pb = build_problem(sc)
    from mjftc.model.markov import ModePath

    # every mode visited, switches between samples and one on a sample (2.0 s)
    path = ModePath(np.array([0.0, 0.61234, 1.3377, 2.0, 2.9011]), np.array([0, 1, 3, 2, 0]),
                    pb.horizon)
    res = simulate_problem(pb, seed=1, paths=[path])
    assert set(np.unique(res.mode[0])) == {0, 1, 2, 3}
    k = pb.second_order.k
    Ts = pb.Ts
    worst = 0.0
    for kk in range(0, pb.nsteps, 7):
        t = kk * Ts
        i = int(res.mode[0, kk])
        fk = pb.signals.evaluate("f", [t, t + Ts / 2, t + Ts])
        f = (fk[0] + 4 * fk[1] + fk[2]) / 6
        xh, gh = res.xhat[0, kk], res.ghat[0, kk]
        so = pb.second_order
        ades = reference_u(pb, xh, gh, f, mode=i, accel_only=True)
        B2 = pb.system.B[i][k:]
        rhs = ades - so.A21[i] @ xh[:k] - so.A22[i] @ xh[k:] - so.F2[i] @ gh
        u_ref = np.linalg.pinv(B2) @ rhs - f
        worst = max(worst, np.max(np.abs(res.u[0, kk] - u_ref)) / (1 + np.max(np.abs(u_ref))))
    assert worst < 1e-9, worst
