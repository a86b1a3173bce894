"""Metric functions (mjftc.analysis.metrics, .comparison and .tuning) against analytic signals."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from mjftc.analysis.comparison import fault_onsets, segment_response_time
from mjftc.analysis.metrics import (
    iae,
    ise,
    overshoot,
    response_time,
    settling_time,
    total_variation,
)
from mjftc.analysis.tuning import sliding_time, tune_baselines

DT = 1e-4


def _step2(zeta, wn, t):
    """Unit step response of wn^2 / (s^2 + 2 zeta wn s + wn^2), underdamped."""
    wd = wn * math.sqrt(1 - zeta**2)
    phi = math.acos(zeta)
    return 1 - np.exp(-zeta * wn * t) / math.sqrt(1 - zeta**2) * np.sin(wd * t + phi)


@pytest.mark.parametrize("zeta,wn", [(0.3, 4.0), (0.5, 10.0), (0.7, 2.0)])
def test_overshoot_second_order(zeta, wn):
    t = np.arange(0, 20 / (zeta * wn), DT)
    y = _step2(zeta, wn, t)
    mp = math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    assert overshoot(y, ref=1.0) == pytest.approx(mp, rel=1e-6)


@pytest.mark.parametrize("zeta,wn,band", [(0.3, 4.0, 0.02), (0.5, 10.0, 0.05)])
def test_settling_time_second_order(zeta, wn, band):
    # |y - 1| has its extremes at t_k = k pi / wd with value exp(-zeta wn t_k): the settling
    # time lies on the decreasing branch after the last extreme above the band
    wd = wn * math.sqrt(1 - zeta**2)
    K = math.floor(math.log(1 / band) / (zeta * wn) * wd / math.pi)
    tk = K * math.pi / wd
    ts = brentq(lambda s: abs(_step2(zeta, wn, np.array([s]))[0] - 1) - band, tk,
                tk + math.pi / wd)
    t = np.arange(0, ts + 5, DT)
    assert settling_time(t, _step2(zeta, wn, t), 1.0, band) == pytest.approx(ts, abs=2 * DT)


def test_settling_time_never_and_always():
    t = np.linspace(0, 1, 101)
    assert settling_time(t, np.ones_like(t), 0.0, 0.1) is None
    assert settling_time(t, np.zeros_like(t), 0.0, 0.1) == 0.0


@pytest.mark.parametrize("tau", [0.05, 0.3])
def test_response_time_first_order_lag(tau):
    # estimate ghat of a step g = A at t0 through a first-order lag: |g - ghat| = A e^(-t/tau)
    t0, A = 0.5, 2.0
    t = np.arange(0, 5, DT)
    err = np.where(t >= t0, A * np.exp(-(t - t0) / tau), 0.0)
    expected = tau * math.log(1 / 0.1)
    assert response_time(t, err, A, t0) == pytest.approx(expected, abs=2 * DT)
    assert segment_response_time(t, err, A, t0) == pytest.approx(expected, abs=2 * DT)


def test_segment_response_time_ignores_later_events():
    # a second event at t1 (new onset) would make the whole-record definition wrong
    t0, t1, tau, A = 0.5, 2.0, 0.1, 1.0
    t = np.arange(0, 4, DT)
    err = np.where(t >= t0, A * np.exp(-(t - t0) / tau), 0.0)
    err = np.where(t >= t1, A * np.exp(-(t - t1) / tau), err)
    exp = tau * math.log(10)
    assert segment_response_time(t, err, A, t0, t1) == pytest.approx(exp, abs=2 * DT)
    assert response_time(t, err, A, t0) == pytest.approx(t1 - t0 + exp, abs=2 * DT)
    # never inside before t_end: None
    assert segment_response_time(t, err, A, t0, t0 + 0.1) is None


def test_total_variation_known():
    t = np.linspace(0, 1, 4001)  # samples include the peaks at 1/4 and 3/4
    assert float(total_variation(3 * np.sin(2 * np.pi * t))) == pytest.approx(12.0, rel=1e-12)
    u = np.column_stack([t, -2 * t])
    np.testing.assert_allclose(total_variation(u), [1.0, 2.0])


def test_iae_ise_closed_forms():
    a, T = 3.0, 2.0
    t = np.arange(0, T + DT / 2, DT)
    e = np.exp(-a * t)
    assert iae(t, e) == pytest.approx((1 - math.exp(-a * T)) / a, rel=1e-6)
    assert ise(t, e) == pytest.approx((1 - math.exp(-2 * a * T)) / (2 * a), rel=1e-6)
    t = np.linspace(0, 2 * np.pi, 20001)
    assert iae(t, np.sin(t)) == pytest.approx(4.0, rel=1e-6)
    assert ise(t, np.sin(t)) == pytest.approx(np.pi, rel=1e-6)


def test_fault_onsets_paper_signals():
    t = np.arange(0, 4, 1e-3)
    fa = np.where(t < 0.5, 0, np.where(t < 2, t * np.exp(-0.8 * t), 0.8 * np.sin(np.pi * t)))
    w = np.where(t < 2, 0, np.exp(-0.8 * t))
    g = np.column_stack([fa + w, fa + w, w])
    ons = fault_onsets(t, g)
    assert [o[0] for o in ons] == pytest.approx([0.5, 2.0])
    assert ons[0][1] == [0, 1] and ons[1][1] == [0, 1, 2]
    assert fault_onsets(t, np.sin(t)[:, None]) == []  # smooth: no onset
    assert fault_onsets(t, np.ones((t.size, 1)))[0][0] == 0.0  # g(0) != 0: onset at t0


def test_sliding_time_ntsm_closed_form():
    A, b, k2, pq = 0.5, 0.02, 20.0, 7 / 5
    e = 1 - 1 / pq
    exact = k2 ** (-1 / pq) * (A**e - b**e) / e
    assert sliding_time(A, b, k2, pq) == pytest.approx(exact, rel=1e-8)


def test_sliding_time_matches_ode():
    # NFTSM on s = 0 with chi: z' = -(k2 (z + z^2/k1))^(q/p) - chi z, integrated independently
    A, b, k1, k2, pq, chi = 0.5, 0.02, 1.0, 20.0, 7 / 5, 0.5

    def rhs(_, z):
        return [-(k2 * (z[0] + z[0] ** 2 / k1)) ** (1 / pq) - chi * z[0]]

    ev = lambda _, z: z[0] - b  # noqa: E731
    ev.terminal = True
    sol = solve_ivp(rhs, (0, 10), [A], events=ev, rtol=1e-10, atol=1e-12)
    assert sliding_time(A, b, k2, pq, 1 / k1, 2.0, chi) == pytest.approx(sol.t_events[0][0],
                                                                          rel=1e-6)


def test_tuning_rule_equal_sliding_time(paper):
    ctrl = paper.controller
    band = paper.simulation.settle_band
    x0 = np.array(paper.initial.x)
    r = tune_baselines(ctrl, x0, np.zeros(3), band)
    pq = ctrl.p / ctrl.q
    # SMC on its surface: A -> b in ln(A/b)/c
    assert math.log(r["A"] / band) / r["smc"]["c"] == pytest.approx(r["T_s"], rel=1e-9)
    # NTSM per axis: same nominal sliding time as the NFTSM of that axis
    for a in range(3):
        A = max(abs(x0[a]), 10 * band)
        nf = sliding_time(A, band, ctrl.k2, pq, 1 / ctrl.k1, ctrl.gamma)
        assert sliding_time(A, band, r["ntsm"]["k2"][a], pq) == pytest.approx(nf, rel=1e-7)
    # PD poles at -c_eq and -epsilon
    poles = np.sort(np.roots([1, r["pd"]["kd"], r["pd"]["kp"]]).real)
    np.testing.assert_allclose(poles, sorted([-ctrl.epsilon, -r["c_eq"]]), rtol=1e-9)
