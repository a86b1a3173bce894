"""analysis/nan_reductions: numpy's NaN reductions, the same bits (an all-NaN slice's NaN
and its sign included), with no all-NaN warning and no change to the process's warning
filters, on several threads at once."""

import threading
import warnings

import numpy as np
import pytest

from mjftc.analysis import metrics, statistics
from mjftc.analysis import nan_reductions as nr


def _with_gaps(shape, seed=0):
    a = np.random.default_rng(seed).normal(size=shape)
    a[a > 1.2] = np.nan  # scattered NaN
    a[:, 2] = np.nan  # an all-NaN column
    a[3, :] = np.nan  # an all-NaN row
    return a


@pytest.mark.parametrize("name, args", [("nanmean", ()), ("nanmax", ()),
                                        ("nanpercentile", ([5, 50, 95],))])
@pytest.mark.parametrize("axis", [0, 1, None])
def test_equal_to_numpy_bit_for_bit_and_never_warn(name, args, axis):
    a = _with_gaps((7, 5))
    a[0, 0] = -np.nan  # a NaN with its sign bit set among the values
    ours, theirs = getattr(nr, name), getattr(np, name)
    for x in (a, np.full((3, 4), np.nan)):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            want = np.asarray(theirs(x, *args, axis=axis))
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            got = np.asarray(ours(x, *args, axis=axis))
        assert got.shape == want.shape
        np.testing.assert_array_equal(got.view(np.int64), want.view(np.int64))


def test_bands_and_metrics_on_threads_leave_no_warning_and_no_filter():
    """Four threads computing percentile bands and NaN-aware metrics of arrays with all-NaN
    columns at once, many times (catch_warnings on each, as before, let warnings through
    and could leave a filter behind): no warning reaches the main thread's record, and the
    filter list is the one the threads started with."""
    a = _with_gaps((40, 30))
    before = list(warnings.filters)
    errors = []

    def work():
        try:
            for _ in range(200):
                statistics._percentile_bands(a.copy(), True, 0)
                metrics.rms(a, axis=0)
                metrics._nanmax(a, axis=0)
        except BaseException as exc:  # noqa: BLE001
            errors.append(exc)

    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        inside = list(warnings.filters)
        threads = [threading.Thread(target=work) for _ in range(4)]
        for th in threads:
            th.start()
        for th in threads:
            th.join()
        assert list(warnings.filters) == inside
    assert not errors
    assert not [w for w in seen if issubclass(w.category, RuntimeWarning)], seen
    assert list(warnings.filters) == before
