"""Designs beyond Theorem 1: the mode-independent observer (one gain set, a common Lyapunov
matrix) and partly unknown transition rates ("?" entries). Every verdict is checked by the
exact mean-square test of mjftc.design.certify (the second-moment operator, numpy/scipy, no
SDP solver), at the generators or completions named."""

from __future__ import annotations

import numpy as np
import pytest

from mjftc.design.certify import certify, error_matrices, ms_abscissa
from mjftc.design.lmi import design_lmi
from mjftc.errors import DesignInfeasible, ScenarioError
from mjftc.model.markov import Generator
from mjftc.model.partial_rates import PartialGenerator
from mjftc.model.system import MarkovJumpSystem


def two_mode(A, F, Pi=((-1.0, 1.0), (2.0, -2.0)), C=None):
    A, F = np.asarray(A, float), np.asarray(F, float)
    C = np.array([np.eye(2)] * 2) if C is None else np.asarray(C, float)
    B = np.array([[[0.0], [1.0]]] * 2)
    return MarkovJumpSystem(A, B, C, F, Generator(np.asarray(Pi, float)), ("x1", "x2"),
                            ("m", "m/s"))


OSC = [[0.0, 1.0], [-1.0, 0.0]]


def test_mode_independent_infeasible_where_mode_dependent_exists():
    """Fault gain halves in mode 2 (F_2 = F_1 / 2, a loss of effectiveness acting on g too).
    One (Q, T) for both modes needs F_1^T Q = T = F_2^T Q (C = I), i.e. Q (F_1 - F_2) = 0,
    which no Q > 0 satisfies: infeasible by hand. The solver must say "infeasible" (a
    proof), not fail; the mode-dependent design exists and passes the exact test."""
    s = two_mode([OSC, OSC], [[[0.0], [1.0]], [[0.0], [0.5]]])
    g = design_lmi(s, zeta=1.0)
    assert ms_abscissa(error_matrices(s, g), s.generator.Pi) < 0
    with pytest.raises(DesignInfeasible) as exc:
        design_lmi(s, zeta=1.0, mode_independent=True)
    assert exc.value.reason == "infeasible"
    assert "proved that no solution exists" in str(exc.value)


def test_mode_independent_certified_for_any_generator():
    """Mode 2 is unstable open loop (x1'' = x1). One gain set from a common Lyapunov matrix
    must be mean-square stable for every generator: checked exactly for rates from 1e-3 to
    1e4 1/s, and, for contrast, each mode's error matrix is Hurwitz with the common gains
    (a common Lyapunov matrix implies it)."""
    s = two_mode([OSC, [[0.0, 1.0], [1.0, 0.0]]], [[[0.0], [1.0]]] * 2)
    g = design_lmi(s, zeta=1.0, mode_independent=True)
    assert g.design["method"] == "lmi-mode-independent" and g.design["any_generator"]
    np.testing.assert_array_equal(g.L[0], g.L[1])
    np.testing.assert_array_equal(g.T[0], g.T[1])
    M = error_matrices(s, g)
    assert all(np.max(np.linalg.eigvals(M[i]).real) < 0 for i in range(2))
    for a, b in ((1e-3, 1e-3), (1.0, 5.0), (100.0, 0.1), (1e4, 1e4), (0.0, 3.0)):
        Pi = np.array([[-a, a], [b, -b]])
        assert ms_abscissa(M, Pi) < -1e-3, (a, b)
        s2 = two_mode(s.A, s.F, Pi)
        assert certify(s2, g).certified


# ------------------------------------------------------------------ partly unknown rates
PAPER_PARTIAL = [[-0.36, "?", "?", 0.04],   # diagonal known: the unknowns share 0.32 1/s
                 ["?", "?", 0.16, 0.04],     # diagonal unknown: pi_21 any rate >= 0
                 [0.64, 0.16, -0.84, 0.04],  # known
                 [0.64, "?", 0.16, "?"]]     # diagonal unknown: pi_42 any rate >= 0


@pytest.fixture(scope="module")
def partial_paper():
    from mjftc.scenario.assemble import build_system_partial
    from mjftc.scenario.schema import resolve_scenario, scenario_from_dict

    d = resolve_scenario("paper").model_dump(mode="json", exclude={"base_dir"})
    d["markov"]["generator"] = PAPER_PARTIAL
    system, rates = build_system_partial(scenario_from_dict(d, "partial"))
    g = design_lmi(system, zeta=1.0, Ts=1e-3, rates=rates, Lambda_scale=1000.0)
    return system, rates, g


THREE = [OSC, [[0.0, 1.0], [1.0, 0.0]], [[0.0, 1.0], [-2.0, -1.0]]]  # mode 2 unstable
THREE_PARTIAL = [[-1.0, "?", "?"], ["?", "?", 0.3], [0.2, 0.1, -0.3]]


def test_unknown_rates_design_holds_for_200_completions():
    """Three modes (one open-loop unstable), row 1 with its diagonal known (the unknowns
    share 1 1/s), row 2 with its diagonal unknown (pi_21 any rate >= 0). The gains are
    designed once; 200 admissible completions (Dirichlet shares; pi_21 log-uniform up to
    1e5 1/s or 0, so |pi_22| up to ~1e5) are each checked with the exact mean-square test."""
    rates = PartialGenerator(THREE_PARTIAL)
    s = MarkovJumpSystem(np.array(THREE), np.array([[[0.0], [1.0]]] * 3),
                         np.array([np.eye(2)] * 3), np.array([[[0.0], [1.0]]] * 3),
                         rates.nominal(), ("x1", "x2"), ("m", "m/s"))
    g = design_lmi(s, zeta=1.0, rates=rates)
    assert g.design["certified"] and g.design["unknown_rate_bound"] >= 1e6
    M = error_matrices(s, g)
    rng = np.random.default_rng(13)
    worst, biggest = -np.inf, 0.0
    for _ in range(200):
        Pi = rates.sample(rng, max_rate=1e5).Pi
        assert rates.contains(Pi) and np.allclose(Pi.sum(axis=1), 0, atol=1e-9 * abs(Pi).max())
        worst = max(worst, ms_abscissa(M, Pi))
        biggest = max(biggest, -Pi.min())
    assert worst < -1e-3
    assert biggest > 1e4  # very large |pi_ii| were among them
    # the design for the nominal completion alone carries no such guarantee: its Lyapunov
    # matrices fail the vertex conditions
    g0 = design_lmi(s, zeta=1.0)
    assert not certify(s, g0, rates=rates).certified


def test_unknown_rates_paper_design_certified(partial_paper):
    """The paper plant with four "?" rows: certified at every vertex, and the exact test at
    20 completions with rates up to 1e5 1/s."""
    system, rates, g = partial_paper
    assert g.design["certified"] and g.design["unknown_rate_bound"] >= 1e6
    M = error_matrices(system, g)
    rng = np.random.default_rng(2)
    assert max(ms_abscissa(M, rates.sample(rng, max_rate=1e5).Pi) for _ in range(20)) < -1e-3


def test_vertex_conditions_fail_for_gains_designed_without_them(partial_paper):
    """The certificate can fail: zero the observer gain (A - L C = A, marginal) and the
    vertex check must reject it."""
    from dataclasses import replace

    system, rates, g = partial_paper
    bad = replace(g, L=np.zeros_like(g.L))
    c = certify(system, bad, Ts=1e-3, rates=rates)
    assert not c.certified and c.vertex_phi_max is not None and max(c.vertex_phi_max) >= 0


@pytest.mark.parametrize("row, words", [
    ([[-1.0, -0.5, "?"], ["?", "?", 1.0], [0.0, 0.0, 0.0]], "[1][2] = -0.5"),
    ([[-0.3, 0.2, 0.2, "?"], ["?"] * 4, ["?"] * 4, ["?"] * 4], "more than |pi_11| = 0.3"),
    ([[0.5, "?"], ["?", "?"]], "must be <= 0"),
    ([[-1.0, 0.5], ["?", "?"]], "row 1 sums to"),
])
def test_rows_that_cannot_belong_to_a_generator(row, words):
    with pytest.raises(ScenarioError) as exc:
        PartialGenerator(row)
    assert words in str(exc.value) and "\n" not in str(exc.value)


def test_vertices_against_brute_force():
    """The vertex form against its definition: for fixed P_j and random completions, the
    rate term sum_j pi_ij P_j minus the unknown-diagonal terms sum_{j in U} pi_ij (P_j - P_i)
    has a largest eigenvalue no larger than the worst vertex's (lambda_max is convex)."""
    rng = np.random.default_rng(5)
    rates = PartialGenerator([[-1.0, "?", "?"], ["?", "?", 0.3], [0.2, 0.1, -0.3]])
    P = [np.diag([3.0, 1.0]), np.diag([1.0, 2.5]), np.array([[2.0, 0.5], [0.5, 1.0]])]
    for i in range(3):
        verts, below = rates.vertices(i)
        vmax = max(np.max(np.linalg.eigvalsh(sum(c * P[j] for c, j in t))) for t in verts)
        for _ in range(50):
            Pi = rates.sample(rng).Pi
            term = sum(Pi[i, j] * P[j] for j in range(3))
            extra = sum(Pi[i, j] * (P[j] - P[i]) for j in below) if below else 0
            assert np.max(np.linalg.eigvalsh(term - extra)) <= vmax + 1e-9
