"""Per-run draws of a scenario (Problem.draw_run) against their laws.

False-alarm rate: two KS tests at p > 1e-3 (1e-3 each) and three choice frequencies within
4 binomial sigma (6.3e-5 each): 2.2e-3 for the test; one seed, not chosen by trying.
"""

import numpy as np
import pytest
import scipy.stats
from conftest import matrices_scenario

from mjftc.scenario.assemble import build_problem


def test_per_run_parameter_draws_follow_their_laws():
    """randomize.parameters: uniform, normal and choice draws over 4000 runs against their
    laws (KS tests; choice frequencies within 4 sigma); the nominal value where a parameter
    is not randomised; the draws reproducible per (seed, run)."""
    sc = matrices_scenario(
        parameters={"a": 0.5, "b": 1.0, "c": 2.0, "d": 7.0},
        channels={"g": ["a*sin(t) + b", "c + d"], "f": ["0", "0"]},
        randomize={"parameters": {
            "a": {"dist": "uniform", "low": 0.2, "high": 0.8},
            "b": {"dist": "normal", "mean": 1.0, "std": 0.5},
            "c": {"dist": "choice", "values": [1.0, 2.0, 4.0]}}})
    pb = build_problem(sc)
    draws = np.array([pb.draw_run(9, r)[2] for r in range(4000)])
    assert pb.param_names == ["a", "b", "c", "d"]
    assert scipy.stats.kstest(draws[:, 0], "uniform", args=(0.2, 0.6)).pvalue > 1e-3
    assert scipy.stats.kstest(draws[:, 1], "norm", args=(1.0, 0.5)).pvalue > 1e-3
    freq = np.array([np.mean(draws[:, 2] == v) for v in (1.0, 2.0, 4.0)])
    assert np.all(np.abs(freq - 1 / 3) < 4 * np.sqrt((1 / 3) * (2 / 3) / 4000)), freq
    assert np.all(draws[:, 3] == 7.0)
    np.testing.assert_array_equal(pb.draw_run(9, 17)[2], draws[17])


@pytest.mark.parametrize("initial", ["stationary", [0.3, 0.7], [0.0, 1.0]])
def test_random_initial_mode_is_what_rng_choice_draws(initial):
    """draw_run's initial mode is numpy's ``rng.choice(n, p=probs / probs.sum())`` draw for
    the same generator, bit for bit (one uniform; the table built once per problem), for
    3000 runs; and the stream after it is the same (the x0 draw that follows agrees)."""
    from mjftc.model.markov import run_rng
    from mjftc.scenario.assemble import build_problem

    sc = matrices_scenario(randomize={"initial_mode": initial, "x0_spread": [0.1, 0, 0, 0]})
    pb = build_problem(sc)
    gen = pb.system.generator
    probs = gen.stationary() if initial == "stationary" else np.asarray(initial, float)
    seen = set()
    for run in range(3000):
        i0, x0, _, _ = pb.draw_run(4, run)
        rng = run_rng(4, run)
        assert i0 == int(rng.choice(gen.n_modes, p=probs / probs.sum())), run
        assert x0[0] == pb.x0[0] + rng.uniform(-1.0, 1.0, size=pb.x0.shape)[0] * 0.1
        seen.add(i0)
    assert seen == {m for m in range(2) if probs[m] > 0}
