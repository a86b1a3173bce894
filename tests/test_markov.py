"""CTMC generator and exact path sampling, against statistical laws with stated tolerances.

False-alarm rates (the probability that a correct sampler fails; seeds are one per test,
not chosen by trying): "within 4 sigma" is two-sided under the normal approximation,
6.3e-5 per comparison (occupation: 4 modes; jump frequencies: 12 pairs; transient laws: 4
and 20 comparisons; holding-time means: 4), 3e-3 for the whole file with the KS tests'
p > 1e-3 (four tests, 1e-3 each: 4e-3). The "+ 1" and "+ 1e-12" only cover p = 0 or 1.
"""

import numpy as np
import pytest
import scipy.linalg
import scipy.stats

from mjftc.errors import ScenarioError
from mjftc.model import markov
from mjftc.model.markov import Generator, run_rng

PI = np.array([[-0.36, 0.16, 0.16, 0.04], [0.64, -0.84, 0.16, 0.04],
               [0.64, 0.16, -0.84, 0.04], [0.64, 0.16, 0.16, -0.96]])  # eq. (52)


def test_stationary_is_left_null_vector():
    p = Generator(PI).stationary()
    ns = scipy.linalg.null_space(PI.T)[:, 0]
    np.testing.assert_allclose(p, ns / ns.sum(), rtol=1e-10)
    assert abs(p.sum() - 1) < 1e-12


@pytest.mark.parametrize("bad, words", [
    ([[-1, 1], [1, -2]], "row 2 sums to"),
    ([[-1, 1, 0], [1, -1, 0]], "square"),
    ([[1, -1], [1, -1]], "row 1 has negative rate"),
    ([[-1, np.inf], [1, -1]], "finite"),
])
def test_invalid_generator_names_row_and_reason(bad, words):
    with pytest.raises(ScenarioError, match=words):
        Generator(bad)


def test_occupation_fractions_within_4_sigma():
    gen = Generator(PI)
    p = gen.stationary()
    T, nb = 20000.0, 200  # batch means over 200 batches of 100 s
    path = gen.sample_path(run_rng(3, 0), 0, T)
    edges = np.linspace(0, T, nb + 1)
    ends = np.append(path.times[1:], T)
    occ = np.zeros((nb, gen.n_modes))
    for b in range(nb):
        lo, hi = edges[b], edges[b + 1]
        seg = np.clip(np.minimum(ends, hi) - np.maximum(path.times, lo), 0, None)
        occ[b] = np.bincount(path.modes, weights=seg, minlength=gen.n_modes) / (hi - lo)
    mean = occ.mean(0)
    sem = occ.std(0, ddof=1) / np.sqrt(nb)
    assert np.all(np.abs(mean - p) < 4 * sem), (mean, p, sem)


def test_holding_times_exponential_ks():
    gen = Generator(PI)
    path = gen.sample_path(run_rng(5, 0), 0, 20000.0)
    hold = np.diff(path.times)
    left = path.modes[:-1]
    for i in range(4):
        h = hold[left == i]
        assert h.size > 200
        pv = scipy.stats.kstest(h, "expon", args=(0, 1 / -PI[i, i])).pvalue
        assert pv > 1e-3, (i, pv)


def test_jump_frequencies_match_jump_chain():
    gen = Generator(PI)
    path = gen.sample_path(run_rng(7, 0), 0, 20000.0)
    J = gen.jump_chain()
    a, b = path.modes[:-1], path.modes[1:]
    for i in range(4):
        n = np.sum(a == i)
        for j in range(4):
            if i == j:
                assert np.sum((a == i) & (b == j)) == 0
                continue
            k = np.sum((a == i) & (b == j))
            sd = np.sqrt(n * J[i, j] * (1 - J[i, j]))
            assert abs(k - n * J[i, j]) < 4 * sd + 1, (i, j, k, n * J[i, j])


def test_transient_distribution_against_monte_carlo():
    gen = Generator(PI)
    t = 1.5
    p_exact = gen.transient([0, 0, 0, 1], t)
    R = 4000
    modes = np.array([gen.sample_path(run_rng(11, r), 3, 5.0).mode_at(t) for r in range(R)])
    freq = np.bincount(modes, minlength=4) / R
    sd = np.sqrt(p_exact * (1 - p_exact) / R)
    assert np.all(np.abs(freq - p_exact) < 4 * sd + 1e-12)


def test_run_generators_independent_of_order():
    a = run_rng(1, 5).random(3)
    _ = run_rng(1, 4).random(3)
    np.testing.assert_array_equal(a, run_rng(1, 5).random(3))
    assert not np.array_equal(a, run_rng(1, 6).random(3))


def test_mean_holding_times_within_4_sigma():
    """The mean holding time in mode i is 1 / |Pi_ii|; with thousands of visits per mode the
    mean of n exponentials has sd (1/|Pi_ii|) / sqrt(n), so a 10 % error is > 6 sigma."""
    gen = Generator(PI)
    path = gen.sample_path(run_rng(13, 0), 0, 1e5)
    hold = np.diff(path.times)
    left = path.modes[:-1]
    for i in range(4):
        h = hold[left == i]
        assert h.size > 3000, (i, h.size)
        tau = 1.0 / -PI[i, i]
        assert abs(h.mean() - tau) < 4 * tau / np.sqrt(h.size), (i, h.mean(), tau)


def test_transient_law_from_one_mode_at_several_times():
    """P(r(t) = i | r(0) = 1) against p0^T expm(Pi t) at early and late times, out of the
    stationary distribution (where a wrong holding-time law shows most), within 4 sigma."""
    gen = Generator(PI)
    ts = np.array([0.25, 0.5, 1.0, 2.0, 4.0])
    R = 20000
    modes = np.array([gen.sample_path(run_rng(17, r), 0, 4.0).mode_at(ts) for r in range(R)])
    for k, t in enumerate(ts):
        p = scipy.linalg.expm(np.asarray(PI) * t)[0]
        freq = np.bincount(modes[:, k], minlength=4) / R
        sd = np.sqrt(p * (1 - p) / R)
        assert np.all(np.abs(freq - p) < 4 * sd + 1e-12), (t, freq, p)



def _plain_path(gen, rng, i0, horizon):
    """The sampling written plainly with numpy (the loop before it was made faster)."""
    q = -np.diag(gen.Pi)
    cum = np.cumsum(gen.jump_chain(), axis=1)
    times, modes, t, i = [0.0], [i0], 0.0, i0
    while q[i] > 0:
        t += rng.exponential(1.0 / q[i])
        if t >= horizon:
            break
        i = min(int(np.searchsorted(cum[i], rng.random() * cum[i, -1], side="right")),
                gen.n_modes - 1)
        times.append(t)
        modes.append(i)
    return np.array(times), np.array(modes)


@pytest.mark.parametrize("Pi", [
    [[-3.0, 2.0, 1.0], [1.0, -2.0, 1.0], [2.0, 2.0, -4.0]],
    [[-0.7, 0.2, 0.5, 0.0], [0.1, -0.1, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0], [1.0, 1.0, 1.0, -3.0]],
])
def test_sample_path_draws_what_the_plain_numpy_loop_draws(Pi):
    """The fast sampler (Python floats, bisect) gives the same bits as the plain numpy loop
    for 2000 generators of a campaign, absorbing mode included, and leaves each generator
    where the plain loop leaves it (the next draw agrees too)."""
    gen = Generator(np.array(Pi))
    for run in range(2000):
        i0 = run % gen.n_modes
        a, b = run_rng(9, run), run_rng(9, run)
        p = gen.sample_path(a, i0, 7.5)
        t, m = _plain_path(gen, b, i0, 7.5)
        assert p.times.tobytes() == t.tobytes() and (p.modes == m).all(), run
        assert a.random() == b.random()


_SEEDS = [0, 1, 7, 12345, 2**32 - 1, 2**32, 2**40 + 3, 2**127 + 5, 2**130 + 9]
_RUNS = [0, 1, 2, 17, 255, 10**6, 2**31, 2**32 - 1]


@pytest.mark.parametrize("seed", _SEEDS)
def test_batch_seed_words_are_numpys_seedsequence(seed):
    """markov._seed_words (SeedSequence's pool mixed once per seed, the run's word mixed in
    for all runs at once) against numpy's SeedSequence(seed, spawn_key=(run,))
    .generate_state(4, uint64), and PCG64's state from them against numpy's PCG64, for
    seeds of one to five 32-bit words and runs from 0 to 2^32 - 1."""
    words = markov._seed_words(seed, _RUNS)
    for r, w in zip(_RUNS, words, strict=True):
        ss = np.random.SeedSequence(seed, spawn_key=(r,))
        np.testing.assert_array_equal(w, ss.generate_state(4, np.uint64))
        assert markov._pcg64_state(w) == np.random.PCG64(ss).state


def test_batch_generators_draw_what_run_rng_draws(monkeypatch):
    """run_rngs yields, run after run, a generator in run_rng's state: the same uniforms,
    exponentials and normals, without run_rng (the batch path); runs of 2^32 and beyond
    (out of its range) fall back to run_rng."""
    def draws(g):
        return np.concatenate([g.random(3), g.standard_exponential(3), g.normal(size=3)])

    runs = [5, 0, 2**32 - 1, 77]
    want = [draws(run_rng(11, r)) for r in runs]
    with monkeypatch.context() as m:
        m.setattr(markov, "run_rng", None)  # the batch path never calls it
        got = [draws(g) for g in markov.run_rngs(11, runs)]
    np.testing.assert_array_equal(got, want)
    big = [2**32, 3 * 2**40]
    assert markov._seed_words(11, big) is None
    np.testing.assert_array_equal([draws(g) for g in markov.run_rngs(11, big)],
                                  [draws(run_rng(11, r)) for r in big])


def test_batch_generators_fall_back_when_numpy_seeds_otherwise(monkeypatch):
    wrong = markov._seed_words(3, [0, 1, 2]) ^ np.uint64(1)
    monkeypatch.setattr(markov, "_seed_words", lambda seed, runs: wrong)
    for r, g in zip(range(3), markov.run_rngs(3, range(3)), strict=True):
        assert g.bit_generator.state == run_rng(3, r).bit_generator.state
