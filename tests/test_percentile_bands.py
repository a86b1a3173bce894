"""The percentile bands of :mod:`mjftc.analysis.order_stats` against numpy's, bit for bit.

Every comparison is of the IEEE bits (:func:`_same_bits`: the sign of a zero and the bits
of a NaN count), of the kernel called directly (any number of runs) and through
``statistics._percentile_bands`` as the summary calls it (numpy below BANDS_MIN_RUNS).
"""

import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from mjftc.analysis import order_stats as ost
from mjftc.analysis.statistics import BANDS_MIN_RUNS, _percentile_bands

Q = [5, 50, 95]


def _numpy(a: np.ndarray, axis: int = 1) -> np.ndarray:
    """What _percentile_bands returned before the kernel (numpy's percentile when every
    value is finite, nanpercentile otherwise), on a copy."""
    a = np.array(a)
    if np.isfinite(a).all():
        return np.percentile(a, Q, axis=axis, overwrite_input=True).T
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanpercentile(a, Q, axis=axis, overwrite_input=True).T


def _same_bits(x: np.ndarray, y: np.ndarray) -> bool:
    x, y = np.ascontiguousarray(x), np.ascontiguousarray(y)
    return (x.shape == y.shape and np.array_equal(x, y, equal_nan=True)
            and np.array_equal(x.view(np.uint64), y.view(np.uint64)))


def _check(a: np.ndarray, **kw) -> np.ndarray:
    """The kernel's bands of a (times, runs) array equal numpy's; returns its row status."""
    ref = _numpy(a)
    before = a.copy()
    got, status = ost._bands(np.ascontiguousarray(a), **kw)
    assert _same_bits(got, ref)
    assert _same_bits(ost.percentile_bands(a), ref)
    assert _same_bits(a, before)  # left as it is
    if a.shape[1] >= BANDS_MIN_RUNS:
        assert _same_bits(_percentile_bands(a.copy(), True, 1), ref)
    return status


def test_same_bits_sees_the_sign_of_zero():
    assert not _same_bits(np.array([0.0]), np.array([-0.0]))
    assert _same_bits(np.array([np.nan]), np.array([np.nan]))


@pytest.mark.parametrize("runs", [1, 2, 3, 4, 7, 20, 21, 100, 513, 999, 1000, 1001, 1024,
                                  2500, 4099, 10000, 20000])
def test_random_rows_of_many_sizes(runs):
    rng = np.random.default_rng(runs)
    T = 3 if runs > 5000 else 8
    a = rng.standard_normal((T, runs))
    a[1] = rng.exponential(size=runs) ** 3  # skewed
    a[2] = rng.standard_cauchy(size=runs)  # heavy tails
    _check(a)


def test_heavy_ties_and_equal_values():
    rng = np.random.default_rng(1)
    a = rng.integers(0, 4, size=(12, 3000)).astype(float)
    a[3] = 2.5  # every value equal
    a[4] = rng.choice([-1.0, 7.0], size=3000, p=[0.97, 0.03])  # the 95 % rank at the edge
    a[5] = rng.choice([-1.0, 7.0], size=3000, p=[0.03, 0.97])
    a[6, :] = 1.0
    a[6, 1500] = 2.0  # one value apart
    a[7] = np.repeat(rng.standard_normal(30), 100)  # 30 values 100 times each
    assert np.all(_check(a) == 0)


def test_a_shared_value_beside_and_on_the_ranks():
    """Many runs sharing one value exactly (counted, not copied: the ranks above it move
    down by their number), the shared block swept across the 5, 50 and 95 % ranks."""
    rng = np.random.default_rng(14)
    R = 4000
    rows = []
    for centre in np.linspace(0.02, 0.98, 25):
        for size in (0.01, 0.04, 0.15):
            x = np.sort(rng.standard_normal(R))
            v = x[int(centre * (R - 1))]
            k = int(size * R)
            lo = max(0, int(centre * R) - k // 2)
            x[lo:lo + k] = v  # still sorted: the block sits at its value's ranks
            rows.append(rng.permutation(x))
    status = _check(np.array(rows))
    assert np.count_nonzero(status & 3) == 0


def test_all_nan_and_partly_nan_rows():
    rng = np.random.default_rng(2)
    a = rng.standard_normal((12, 2000))
    a[0] = np.nan
    a[1, 1:] = np.nan  # one value left
    a[2, ::2] = np.nan
    a[3, 2:] = np.nan  # two values left
    a[4, :1500] = np.nan  # the sample sees a NaN quarter
    a[5][rng.random(2000) < 0.9] = np.nan
    a[6, -1] = np.nan
    a[7, 1::4] = np.nan  # NaN exactly where some sampled values are
    status = _check(a)
    assert status[0] & 3 == 1


def test_infinities():
    rng = np.random.default_rng(3)
    a = rng.standard_normal((12, 2000))
    a[0] = np.inf
    a[1] = -np.inf
    a[2, :200] = np.inf  # inf at the 95 % ranks: inf - inf in the interpolation
    a[3, :150] = -np.inf
    a[4, ::2] = np.inf
    a[4, 1::2] = -np.inf
    a[5][rng.random(2000) < 0.01] = np.inf
    a[6, :1000] = np.nan
    a[6, 1000:1100] = -np.inf
    a[7, :1] = -np.inf
    a[7, 1:] = np.nan  # a single -inf
    a[8, :1999] = np.nan
    a[8, 1999] = np.inf
    _check(a)


def test_near_identical_values():
    rng = np.random.default_rng(4)
    a = 1.0 + rng.standard_normal((8, 5000)) * 1e-16  # a few distinct doubles
    a[1] = 1.0 + rng.integers(-2, 3, 5000) * np.spacing(1.0)
    a[2] = 0.5744562646538028 + rng.standard_normal(5000) * 1e-13
    a[3] = np.nextafter(0.0, 1.0) * rng.integers(-3, 4, 5000)  # subnormals
    _check(a)


def test_sorted_and_reverse_sorted_rows():
    rng = np.random.default_rng(5)
    a = np.sort(rng.standard_normal((6, 4000)), axis=1)
    _check(a)
    _check(a[:, ::-1].copy())
    _check(np.tile(np.arange(4000.0), (2, 1)))
    _check(np.sort(rng.integers(0, 9, (3, 4000)).astype(float), axis=1))


def test_zeros_of_both_signs_are_numpy_s():
    """Which zero lands on a rank is numpy's partition's business: those rows are numpy's
    (status 2), and the sign of every zero is numpy's."""
    rng = np.random.default_rng(6)
    a = np.round(rng.standard_normal((10, 3000)) * 0.3)  # -0.0 and 0.0 at the median
    a[1] = np.where(rng.random(3000) < 0.5, 0.0, -0.0)
    a[2] = -0.0  # one sign only: the kernel's
    a[3] = 0.0
    a[4, :] = -0.0
    a[4, :2] = np.nan
    a[4, 2] = 0.0
    status = _check(a)
    assert status[1] & 3 == 2 and status[2] == 0 and status[3] == 0
    one = np.array([[-0.0] + [np.nan] * 1500])  # one value: numpy's gamma is 1 there
    _check(one)


def test_rows_done_again_when_the_sample_misleads():
    """Values far above the rest placed exactly where the sample looks make every bracket
    miss its ranks: the row is done again with (-inf, inf), still exact."""
    R = 3001
    rng = np.random.default_rng(7)
    a = rng.standard_normal((4, R))
    for sample in (1000, ost._sample_size(R)):  # single values, blocks of 8
        pos = ost._sample_positions(R, sample)
        b = a.copy()
        b[:, pos] = 1e9 + np.arange(pos.size)
        status = _check(b, sample=sample)
        assert np.all(status & 4)


def test_brackets_of_the_ranks_themselves():
    """A sample of the whole row and no margin: the brackets are the order statistics
    themselves, [x(kp), x(kn)], where (n - 1) q is not an integer, and [x(kp), x(kp)],
    which misses kn, where it is (1001 runs: 50, 500, 950): those rows are done again."""
    rng = np.random.default_rng(13)
    for R, again in [(1001, True), (1002, False)]:
        a = rng.standard_normal((3, R))
        status = _check(a, sample=R, sigmas=-1e9)
        assert np.all((status & 4) > 0) == again


def test_forced_full_brackets():
    rng = np.random.default_rng(8)
    a = rng.standard_normal((6, 2500))
    a[1] = np.nan
    a[2, ::3] = np.inf
    a[3] = rng.integers(0, 3, 2500)
    _check(a, force_full=True)


@pytest.mark.parametrize("sample,sigmas", [(1, 3.5), (8, 0.0), (64, 1.0), (4096, 6.0)])
def test_any_sample_and_margin_gives_the_same_bits(sample, sigmas):
    """Exactness does not depend on the sample: tiny, zero-width or huge brackets."""
    rng = np.random.default_rng(9)
    a = rng.standard_normal((10, 3000))
    a[1] = rng.integers(0, 3, 3000)
    a[2, ::7] = np.nan
    _check(a, sample=sample, sigmas=sigmas)


def test_axis_0_and_strided_input():
    rng = np.random.default_rng(10)
    a = rng.standard_normal((1500, 7))  # (runs, times)
    assert _same_bits(ost.percentile_bands(a, axis=0), _numpy(a, axis=0))
    assert _same_bits(_percentile_bands(a.copy(), False, 0), _numpy(a, axis=0))
    b = rng.standard_normal((5, 4000))[:, ::2]  # not contiguous
    assert _same_bits(ost.percentile_bands(b), _numpy(b))


def test_select_ranks_and_heapsort_against_numpy():
    rng = np.random.default_rng(11)
    for n in [1, 5, 8, 9, 25, 100, 1000]:
        x = rng.integers(-3, 4, n) * 0.5 if n == 100 else rng.standard_normal(n)
        ranks = np.unique(rng.integers(0, n, 5))
        vals = np.empty(ranks.size)
        b1, b2 = np.empty(n), np.empty(n)
        for depth in (48, 0):  # 0: every range heapsorted after one partition
            vals[:] = np.nan
            ost._select_ranks(x, n, ranks, ranks.size, vals, b1, b2, depth)
            assert _same_bits(vals, np.sort(x)[ranks])
        y = x.copy()
        ost._heapsort(y, 0, n)
        assert _same_bits(y, np.sort(x))


def test_campaign_sized_series():
    """Four series shaped like a 10^4-run campaign's last rows: near-identical runs that
    spread, attitudes about a set-point, random walks."""
    rng = np.random.default_rng(12)
    R = 10000
    spread = np.linspace(1e-6, 1e-3, 6)[:, None]
    err = 0.1165 + spread * rng.standard_normal((6, R))
    att = -0.00254 + 1e-5 * rng.standard_normal((6, R)) * np.linspace(0, 1, 6)[:, None]
    walk = np.cumsum(rng.standard_normal((6, R)), axis=0)
    for a in (err, att, walk):
        status = _check(a)
        assert np.count_nonzero(status) <= 1


values = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.sampled_from([0.0, -0.0, 1.0, -1.0, np.nan, np.inf, -np.inf, 1e-300, 2.0]))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                    HealthCheck.data_too_large])
@given(st.data())
def test_property_equal_to_numpy(data):
    T = data.draw(st.integers(1, 3))
    R = data.draw(st.sampled_from([1, 2, 3, 10, 50, 200, 999, 1000, 1300]))
    kind = data.draw(st.sampled_from(["floats", "small set", "normal"]))
    if kind == "floats":
        a = data.draw(hnp.arrays(np.float64, (T, R), elements=values))
    elif kind == "small set":
        pool = data.draw(st.lists(values, min_size=1, max_size=4))
        idx = data.draw(hnp.arrays(np.int64, (T, R), elements=st.integers(0, len(pool) - 1)))
        a = np.asarray(pool, float)[idx]
    else:
        seed = data.draw(st.integers(0, 2**32 - 1))
        a = np.random.default_rng(seed).standard_normal((T, R))
        a[:, data.draw(st.integers(0, R - 1))] = data.draw(values)
    sample = data.draw(st.sampled_from([None, 16, 100]))
    _check(a, sample=sample)
