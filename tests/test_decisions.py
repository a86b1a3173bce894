"""The numbers docs/DECISIONS.md rests its defaults on, reproduced (paper scenario, seed 1).

Each test names the DECISIONS.md entry it reproduces. Variants the library does not offer
as options (the NFTSM without (37)'s factor, f held instead of averaged) run in the numpy
reference loop (sim/reference.py, which the kernel equals to 1e-9) with the one method
replaced for the test, so no kernel is compiled for them.
"""

from __future__ import annotations

import numpy as np
import pytest

import mjftc.control.nftsm as nftsm
from mjftc.estimation.adaptive import error_matrix
from mjftc.scenario.assemble import build_problem
from mjftc.scenario.schema import resolve_scenario
from mjftc.sim.engine import simulate_problem
from mjftc.sim.reference import reference_run


def _late_max_angles(t, x):
    return np.max(np.abs(x[t > 3.0, :3]), axis=0)


@pytest.mark.parametrize("eps, table", [(0.1, (0.289, 0.214, 0.417)),
                                        (1.0, (0.090, 0.115, 0.047)),
                                        (30.0, (0.016, 0.019, 0.0003))])
def test_epsilon_table(eps, table):
    """DECISIONS "Gains": max |phi|, |theta|, |psi| for t > 3 s per epsilon, the table's
    values to 10 % or 5e-4 rad: a late maximum of a chattering run moves with the
    machine's last bits (AVX-512 and AVX2 hosts: 0.289 and 0.299 rad for eps = 0.1, psi
    0.0003 and 0.0006 rad for eps = 30; DECISIONS), the decision it supports does not."""
    sc = resolve_scenario("paper")
    sc.controller.epsilon = eps
    res = simulate_problem(build_problem(sc), seed=1)
    got = _late_max_angles(res.t, res.x[0])
    np.testing.assert_allclose(got, table, rtol=0.1, atol=5e-4)
    assert (np.max(got) < 0.02) == (eps == 30.0)  # only the default meets the target


def _without_37_factor(self, z1, z1d):
    """NFTSM.accel with the reaching term not multiplied by |z2|_d^(1-p/q) (the textbook
    form DECISIONS "Keep (37)'s factor" rejects)."""
    c = self.params
    ki, k2 = self._k1inv(), nftsm.axes(c.k2, self.k, "k2")
    pq, gam, chi = c.p / c.q, self._gamma(), float(c.chi)
    z2 = z1d + chi * z1
    s = z1 + ki * nftsm._sig(z1, gam) + (1.0 / k2) * nftsm._sig(z2, pq)
    reg = (z2**2 + c.z2_floor**2) ** ((1.0 - pq) / 2.0)
    core = nftsm._sig(z2, 2.0 - pq) - chi * z1 * reg
    fast = 1.0 + gam * ki * np.abs(z1) ** (gam - 1.0)
    reach = c.epsilon * s + c.eta * nftsm.sat(s / c.boundary_layer)
    return -(k2 / pq) * (core * fast + reach) - chi * z1d


def test_dropping_the_37_factor_misses_the_target(monkeypatch):
    """DECISIONS "Keep (37)'s factor on the reaching term": without it the attitude stays
    off by more than the 0.02 rad target (measured 0.0229, 0.0253, 0.0015 rad for t > 3 s),
    with it 0.0161, 0.0185, 0.0003 rad."""
    pb = build_problem(resolve_scenario("paper"))
    with_factor = _late_max_angles(*_tx(simulate_problem(pb, seed=1)))
    monkeypatch.setattr(nftsm.NFTSM, "accel", _without_37_factor)
    ref = reference_run(pb, 1, 0)
    without = _late_max_angles(ref.t, ref.x)
    # to 10 % or 5e-4 rad: these late maxima move with the machine (test_epsilon_table)
    np.testing.assert_allclose(with_factor, (0.0161, 0.0185, 0.0003), rtol=0.1, atol=5e-4)
    np.testing.assert_allclose(without, (0.0229, 0.0253, 0.0015), rtol=0.1, atol=5e-4)
    assert np.max(with_factor) < 0.02 < np.max(without)


def _tx(res):
    return res.t, res.x[0]


def test_fast_fault_poles_lead_the_fault_by_zeta_g_dot():
    """DECISIONS "What FAFE is": with every pole fast, ghat ~ g + zeta g', a lead error of
    zeta 0.8 pi = 2.5 N m for the 0.8 sin(pi t) fault, against 0.007 N m with the default
    design (fault poles at -1/zeta); here from the frequency response of the continuous
    error dynamics (eps' = M eps + [0; g'], e_g = g - ghat) at omega = pi. In the sampled
    loop at 1 kHz the fast design is worse still (max |ghat - g| for t >= 3 s: 65 N m)."""
    fast = list(-np.linspace(200.0, 400.0, 6)) + [-450.0, -500.0, -550.0]
    amp = {}
    for name, poles in (("default", None), ("fast", fast)):
        sc = resolve_scenario("paper")
        sc.observer.poles = poles
        pb = build_problem(sc)
        s, g = pb.system, pb.gains
        K = np.einsum("ab,ibp->iap", g.Lambda, g.T)
        M = error_matrix(s.A[0], s.C[0], s.F[0], g.L[0], K[0], g.zeta)
        n, r = s.n, s.r
        Bg = np.zeros((n + r, r))
        Bg[n:] = np.eye(r)
        w = np.pi
        gdot = np.array([0.8 * w, 0.8 * w, 0.0])  # amplitude of g' in the roll, pitch channels
        amp[name] = np.abs(np.linalg.solve(1j * w * np.eye(n + r) - M, Bg) @ gdot)[n:]
        if name == "fast":
            res = simulate_problem(pb, seed=1)
            late = res.t >= 3.0
            sampled = np.max(np.abs(res.ghat[0, late] - res.g[0, late]))
    np.testing.assert_allclose(amp["fast"][:2], 0.8 * np.pi, rtol=0.01)
    assert np.all(amp["default"][:2] < 0.01), amp["default"]
    assert sampled > 10.0, sampled


def test_simpson_average_of_f_removes_the_hold_bias(monkeypatch):
    """DECISIONS "Known f in the sampled loop": with f(t_k) held instead of its Simpson
    average over the period, the residual B (f(t) - f(t_k)) biases ghat by f' Ts / 2 =
    5 pi Ts / 2 = 0.0079 N m in amplitude (seen in the yaw channel, where g is small);
    with the average it is gone (measured 6e-5 N m RMS)."""
    import mjftc.flight as flight

    pb = build_problem(resolve_scenario("paper"))
    res = simulate_problem(pb, seed=1)
    late = res.t >= 3.0
    averaged = np.max(np.abs(res.g[0, late, 2] - res.ghat[0, late, 2]))

    def held(self, t):
        return self.problem.signals.evaluate("f", [t], self.params)[0]

    monkeypatch.setattr(flight.FlightComputer, "known_input", held)
    ref = reference_run(pb, 1, 0)
    late = ref.t >= 3.0
    bias = np.max(np.abs(ref.g[late, 2] - ref.ghat[late, 2]))
    expected = 5 * np.pi * pb.Ts / 2
    assert abs(bias - expected) < 0.1 * expected, (bias, expected)
    assert averaged < 0.05 * expected, averaged
