"""Observer (26) with the FAFE law (28): convergence and decay as designed."""

import numpy as np
import pytest
from conftest import matrices_scenario

from mjftc.api import switch_law
from mjftc.design.poles import place_observer
from mjftc.estimation.adaptive import error_matrix, sampled_error_matrix
from mjftc.scenario.assemble import build_problem, build_system
from mjftc.sim.engine import simulate_problem


def test_fafe_error_matrix_is_similar_to_eso_with_shifted_gain():
    rng = np.random.default_rng(0)
    n, p, r = 5, 4, 2
    A, C, F = rng.normal(size=(n, n)), rng.normal(size=(p, n)), rng.normal(size=(n, r))
    L, K = rng.normal(size=(n, p)), rng.normal(size=(r, p))
    zeta = 0.7
    M = error_matrix(A, C, F, L, K, zeta)
    eso = np.block([[A - (L + zeta * F @ K) @ C, F], [-K @ C, np.zeros((r, r))]])
    a = np.sort_complex(np.linalg.eigvals(M))
    b = np.sort_complex(np.linalg.eigvals(eso))
    np.testing.assert_allclose(a, b, rtol=1e-8, atol=1e-8)


@pytest.mark.parametrize("zeta", [0.0, 1.0])
def test_pole_design_places_the_error_poles(paper, zeta):
    sysm = build_system(paper)
    poles = np.concatenate([-np.linspace(200, 400, 6), np.full(3, -1.0 / max(zeta, 0.05))])
    g = place_observer(sysm, poles, zeta)
    K = np.einsum("ab,ibp->iap", g.Lambda, g.T)
    for i in range(sysm.n_modes):
        M = error_matrix(sysm.A[i], sysm.C[i], sysm.F[i], g.L[i], K[i], zeta)
        np.testing.assert_allclose(np.sort(np.linalg.eigvals(M).real), np.sort(poles), rtol=1e-6)


@pytest.mark.parametrize("zeta", [0.0, 1.0])
def test_constant_fault_estimate_converges_and_error_decays_as_designed(zeta):
    sc = matrices_scenario(markov={"generator": [[0.0]], "initial_mode": 1},
                           channels={"g": ["0.5", "-0.2"], "f": ["0", "0"]},
                           simulation={"horizon": 2.0, "control_rate": 500.0, "substeps": 2})
    sc.plant.A, sc.plant.B = [sc.plant.A[0]], [sc.plant.B[0]]
    sc.observer.zeta = max(zeta, 1e-9) if zeta else 0.0
    sc.observer = switch_law(sc.observer, "observer", "fafe" if zeta else "conventional")
    poles = [-30.0, -35, -40, -45, -20, -25]
    sc.observer.poles = poles
    pb = build_problem(sc)
    res = simulate_problem(pb, seed=0)
    sysm, g = pb.system, pb.gains
    K = np.einsum("ab,ibp->iap", g.Lambda, g.T)
    e = res.x[0] - res.xhat[0]
    # eta = ghat - zeta K C e  (the integrated FAFE state, estimation/adaptive.py)
    eta = res.ghat[0] - g.zeta * (K[0] @ sysm.C[0] @ e.T).T
    eps = np.hstack([e, res.g[0] - eta])
    Me = sampled_error_matrix(sysm.A, sysm.B, sysm.C, sysm.F, g.L, K, g.zeta, pb.Ts)[0]
    # with constant g the sampled error dynamics are autonomous: eps_k = Me^k eps_0
    pred = eps[0]
    worst = 0.0
    for k in range(1, 60):
        pred = Me @ pred
        worst = max(worst, np.max(np.abs(eps[k] - pred)))
    assert worst < 1e-9 * np.max(np.abs(eps[0]))
    # Me's spectrum is the design's image exp(lambda Ts) to O((lambda Ts)^2)
    mu = np.sort(np.abs(np.linalg.eigvals(Me)))
    want = np.sort(np.exp(np.array(poles) * pb.Ts))
    np.testing.assert_allclose(mu, want, atol=0.01)
    # and the fault estimate converges to g
    assert np.max(np.abs(res.g[0, -1] - res.ghat[0, -1])) < 1e-6
