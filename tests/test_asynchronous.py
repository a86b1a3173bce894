"""The asynchronous observer (design/asynchronous.py) and the detector model
(model/detector.py): the exact certificate under the joint chain (true mode, detected mode)
against a Monte Carlo of that chain, the perfect-detector limit against the synchronous
certificate, and the joint chain's true-mode marginal against the original chain."""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.linalg

from mjftc.design.asynchronous import (
    certify_asynchronous,
    design_asynchronous,
    pair_error_matrices,
)
from mjftc.design.certify import error_matrices, ms_abscissa, second_moments
from mjftc.errors import ScenarioError
from mjftc.model.detector import DetectorModel
from mjftc.model.markov import Generator
from mjftc.model.system import MarkovJumpSystem

OSC, SADDLE = [[0.0, 1.0], [-1.0, 0.0]], [[0.0, 1.0], [1.0, 0.0]]


def two_mode(Pi=((-1.0, 1.0), (2.0, -2.0))):
    return MarkovJumpSystem(np.array([OSC, SADDLE]), np.array([[[0.0], [1.0]]] * 2),
                            np.array([np.eye(2)] * 2), np.array([[[0.0], [1.0]]] * 2),
                            Generator(np.asarray(Pi, float)), ("x1", "x2"), ("m", "m/s"))


@pytest.fixture(scope="module")
def designed():
    """The asynchronous design for a detector of mean delay 0.3 s and false alarms at
    0.2 1/s, and Theorem 1's (synchronous) gains, which differ per mode (the asynchronous
    ones come out nearly mode-independent: docs/ASYNCHRONOUS.md)."""
    from mjftc.design.lmi import design_lmi

    s = two_mode()
    det = DetectorModel(0.3, 0.2)
    return s, det, design_asynchronous(s, det, zeta=1.0), design_lmi(s, zeta=1.0)


def test_true_mode_marginal_of_the_joint_chain_is_the_original_chain():
    """Summing the joint distribution over the detected mode must give the original chain's
    transient distribution (the detector never feeds back into r)."""
    Pi = np.array([[-1.0, 0.7, 0.3], [0.5, -0.9, 0.4], [0.2, 0.2, -0.4]])
    det = DetectorModel(0.05, 0.3)
    G = det.joint_generator(Pi)
    q0 = det.initial([0.6, 0.3, 0.1])
    for t in (0.1, 1.0, 5.0):
        q = q0 @ scipy.linalg.expm(G.Pi * t)
        np.testing.assert_allclose(q.reshape(3, 3).sum(axis=1),
                                   Generator(Pi).transient([0.6, 0.3, 0.1], t), atol=1e-12)


def test_design_certified_and_lmis_recomputed(designed):
    s, det, g, _ = designed
    assert g.design["method"] == "lmi-asynchronous" and g.design["certified"]
    c = certify_asynchronous(s, g, det)
    assert c.certified and c.ms_abscissa < 0 and max(c.pair_phi_max) < 0
    # the same gains with a much slower detector than designed for: the exact test decides
    # (it need not agree with the design's, so only its consistency is checked here)
    slow = certify_asynchronous(s, g, DetectorModel(30.0, 0.0))
    assert slow.synchronous_ms_abscissa == pytest.approx(c.synchronous_ms_abscissa)


def _mc_second_moment(M, G, q0_state, eps0, times, runs, seed):
    """E||eps(t)||^2 by simulating the joint chain exactly (exponential holding times) and
    eps' = M_state eps piecewise exactly (expm), independent of the certificate's code."""
    rng = np.random.default_rng(seed)
    gen = Generator(G)
    times = np.asarray(times, float)
    eig = [np.linalg.eig(Mk) for Mk in M]  # expm(M t) = V e^(w t) V^-1 (checked below)
    eig = [(w, V, np.linalg.inv(V)) for w, V in eig]
    for k, (w, V, Vi) in enumerate(eig):
        np.testing.assert_allclose((V * np.exp(w * 0.3)) @ Vi, scipy.linalg.expm(M[k] * 0.3),
                                   atol=1e-10)

    def expm(k, dt):
        w, V, Vi = eig[k]
        return ((V * np.exp(w * dt)) @ Vi).real

    out = np.empty((runs, times.size))
    for q in range(runs):
        path = gen.sample_path(rng, q0_state, float(times[-1]))
        ends = np.append(path.times[1:], np.inf)
        x, t, a = eps0.copy(), 0.0, 0
        for seg, k in enumerate(path.modes):  # walk the segments once, record on the way
            while a < times.size and times[a] <= ends[seg]:
                x = expm(k, times[a] - t) @ x
                t = times[a]
                out[q, a] = x @ x
                a += 1
            if a == times.size:
                break
            x = expm(k, ends[seg] - t) @ x
            t = ends[seg]
    return out.mean(axis=0), out.std(axis=0, ddof=1) / np.sqrt(runs)


def test_exact_joint_second_moment_against_monte_carlo(designed):
    """Theorem 1's gains (per mode) run on the detected mode of a slow detector (mean delay
    2 s, false alarms 0.3 1/s): E||eps(t)||^2 from the second-moment operator of the joint
    chain against 3000 Monte Carlo paths of that chain, within 4 standard errors at three
    times (false-alarm probability about 2e-4). The synchronous second moment (a perfect
    detector) is not: the detector matters and the test can tell."""
    s, _, _, g = designed
    det = DetectorModel(2.0, 0.3)
    M = pair_error_matrices(s, g)
    G = det.joint_generator(s.generator.Pi).Pi
    eps0 = np.array([0.3, -0.2, 1.0])
    times = [0.25, 0.75, 1.5]
    X0 = np.zeros((4, 3, 3))
    X0[0] = np.outer(eps0, eps0)  # r(0) = 1, detected 1: joint state 0
    exact = np.trace(second_moments(M, G, X0, times), axis1=1, axis2=2)
    mean, se = _mc_second_moment(M, G, 0, eps0, times, 3000, seed=7)
    assert np.all(np.abs(mean - exact) < 4 * se), (mean, exact, se)
    Xs = np.zeros((2, 3, 3))
    Xs[0] = np.outer(eps0, eps0)
    sync = np.trace(second_moments(error_matrices(s, g), s.generator.Pi, Xs, times),
                    axis1=1, axis2=2)
    assert np.any(np.abs(sync - exact) > 4 * se)


def test_perfect_detector_limit_is_the_synchronous_certificate(designed):
    """tau_d -> 0 (no false alarms): the joint chain spends O(tau_d) of its time in
    mismatched pairs, so the exact abscissa of Theorem 1's gains under the detector tends to
    the synchronous one, at rate O(tau_d)."""
    s, _, _, g = designed
    a_sync = ms_abscissa(error_matrices(s, g), s.generator.Pi)
    gaps = [abs(certify_asynchronous(s, g, DetectorModel(tau, 0.0)).ms_abscissa - a_sync)
            for tau in (1e-2, 1e-3, 1e-4)]
    assert gaps[2] < 1e-3 * max(1.0, abs(a_sync))
    assert gaps[0] > gaps[1] > gaps[2]
    assert 5 < gaps[1] / gaps[2] < 20  # first order in tau_d


@pytest.mark.parametrize("tau, fa, words", [(0.0, 0.0, "must be a finite number > 0"),
                                            (float("nan"), 0.0, "must be a finite number > 0"),
                                            (0.1, -1.0, "false-alarm rate -1.0")])
def test_detector_bad_input(tau, fa, words):
    with pytest.raises(ScenarioError) as exc:
        DetectorModel(tau, fa)
    assert words in str(exc.value)


# ------------------------------------------------------------------ command line
def _scenario(tmp_path, **observer):
    from mjftc.scenario.schema import dump_scenario, resolve_scenario, scenario_from_dict

    d = resolve_scenario("paper").model_dump(mode="json", exclude={"base_dir"})
    d["observer"].update(observer)
    p = tmp_path / "s.toml"
    p.write_text(dump_scenario(scenario_from_dict(d, "t")))
    return p


def _run(*args):
    from typer.testing import CliRunner

    from mjftc.cli import app

    return CliRunner().invoke(app, [str(a) for a in args])


def test_cli_design_and_verify_asynchronous(tmp_path):
    sc = _scenario(tmp_path, design="lmi-asynchronous", detector_delay=0.02)
    out = tmp_path / "g.json"
    r = _run("design", sc, "--out", out)
    assert r.exit_code == 0, r.stderr
    d = json.loads(out.read_text())["design"]
    assert d["method"] == "lmi-asynchronous" and d["detector"]["tau_d"] == 0.02
    r = _run("verify", sc, "--gains", out, "--json")
    assert r.exit_code == 0, r.stdout + r.stderr
    cert = json.loads(r.stdout)
    assert cert["certified"] and cert["tau_d"] == 0.02
    # any gains under a detector model: Theorem 1's design for the paper scenario
    lmi = tmp_path / "lmi.json"
    assert _run("design", "paper", "--out", lmi).exit_code == 0
    r = _run("verify", "paper", "--gains", lmi, "--detector-delay", 0.1, "--false-alarm", 0.5)
    assert r.exit_code == 0 and "joint chain" in r.stdout, r.stdout + r.stderr
    # gains of another design kind than the scenario's: one line, exit 2
    r = _run("verify", sc, "--gains", lmi)
    assert r.exit_code == 2 and "another design kind" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("args, words", [(["--detector-delay", "0"], "--detector-delay 0.0"),
                                         (["--false-alarm", "-2"], "--false-alarm -2.0")])
def test_cli_verify_bad_detector(tmp_path, args, words):
    g = tmp_path / "g.json"
    g.write_text("{}")
    r = _run("verify", "paper", "--gains", g, *args)
    assert r.exit_code == 2 and words in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_cli_asynchronous_without_a_delay(tmp_path):
    sc = _scenario(tmp_path, design="lmi-asynchronous")
    r = _run("design", sc, "--out", tmp_path / "g.json")
    assert r.exit_code == 2 and "observer.detector_delay: not given" in r.stderr, r.stderr
    assert not (tmp_path / "g.json").exists()
