"""The kernel's own log, exp and power (sim/kernel/lanes.py: polynomials in plain IEEE
arithmetic, so they vectorise without a vector math library) against numpy's (the C
library's, within an ulp of the exact values), in ulps of the result; and the record's
streaming store (lanes._stream) against numpy's assignment, bit for bit."""

import numba
import numpy as np

from mjftc.sim.kernel.lanes import _fence, _sexp, _slog, _spow, _stream


@numba.njit  # not cached: numba would not see an edit of lanes.py, inlined here
def _apply(x, a, pw, out):
    for i in range(x.size):
        out[0, i] = _slog(x[i])
        out[1, i] = _sexp(a[i])
        out[2, i] = _spow(x[i], pw[i])


def _ulps(got, want):
    return np.abs(got - want) / np.spacing(np.abs(want))


def test_log_exp_and_power_are_within_a_few_ulps_of_numpy():
    rng = np.random.default_rng(7)
    n = 100_000
    x = 10.0 ** rng.uniform(-300, 300, n)
    x[: n // 4] = rng.uniform(0.5, 2.0, n // 4)  # around 1, where log is small
    x[n // 4: n // 2] = 10.0 ** rng.uniform(-12, 3, n // 4)  # the laws' |z| range
    a = rng.uniform(-700, 700, n)
    a[: n // 4] = rng.uniform(-1, 1, n // 4)
    pw = rng.choice([1.4, -0.2, 0.6, 2.5, 0.5], n)  # p/q, (1 - p/q)/2, 2 - p/q, ...
    out = np.empty((3, n))
    _apply(x, a, pw, out)
    assert _ulps(out[0], np.log(x)).max() <= 4
    assert _ulps(out[1], np.exp(a)).max() <= 2
    # x^a = exp(a log x): the error of a log x (a few ulps of it) is the relative error of
    # the power, so the bound grows with |a log x|
    sel = slice(n // 4, n // 2)
    want = x[sel] ** pw[sel]
    rel = np.abs(out[2, sel] / want - 1.0)
    bound = 8 * 2.0**-52 * (1.0 + np.abs(pw[sel] * np.log(x[sel])))
    assert np.all(rel <= bound), float(np.max(rel / bound))


@numba.njit  # not cached, as _apply
def _record(src, out, lo):
    for i in range(src.shape[0]):
        for j in range(src.shape[1]):
            for q in range(src.shape[2]):
                _stream(out, i, j, lo + q, src[i, j, q])
    _fence()


def test_the_records_streaming_stores_write_exactly_what_numpy_assigns():
    rng = np.random.default_rng(3)
    src = rng.normal(size=(5, 3, 16))
    src[0, 0, :4] = [np.nan, -0.0, np.inf, 5e-324]
    base = np.zeros((5, 3, 40))
    for out in (base.copy(), np.zeros((40, 3, 5)).transpose(2, 1, 0)):  # strided too
        want = out.copy()
        want[:, :, 7:23] = src
        _record(src, out, 7)
        assert np.array_equal(out.view(np.int64), want.view(np.int64))
