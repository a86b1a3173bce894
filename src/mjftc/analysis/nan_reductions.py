"""numpy's NaN-ignoring reductions without their all-NaN warnings, safe on any thread.

``np.nanmean``, ``np.nanmax`` and ``np.nanpercentile`` warn ("Mean of empty slice",
"All-NaN slice encountered") where a slice is all NaN (a diverged run is NaN after its
divergence) and return NaN there. Silencing them with ``warnings.catch_warnings()`` is not
thread-safe: it swaps the process's global filter list and restores it on exit, so two
threads inside at once (a campaign's chunk threads computing metrics, the summary's two
band threads) restore each other's lists. One thread's warning got through, and an
"ignore RuntimeWarning" filter could stay behind for the rest of the process (a stray
"All-NaN slice encountered" in a full test run; tests/test_nan_reductions.py reproduces
both). These functions return numpy's results bit for bit, the NaN of an all-NaN slice
included (its sign too), and never warn: nothing global changes.
"""

from __future__ import annotations

import numpy as np

__all__ = ["nanmax", "nanmean", "nanpercentile"]


def nanmax(a, axis=None):
    """``np.nanmax(a, axis=axis)``: it is ``np.fmax.reduce`` followed by the warning."""
    return np.fmax.reduce(np.asarray(a, float), axis=axis)


def nanmean(a, axis=None):
    """``np.nanmean(a, axis=axis)``: an all-NaN slice is 0 / 0, as numpy divides it."""
    return _by_slice(np.nanmean, a, (), axis, {}, lambda: np.true_divide(0.0, 0.0))


def nanpercentile(a, q, axis=None, overwrite_input: bool = False):
    """``np.nanpercentile(a, q, axis=axis)``: an all-NaN slice is ``np.nan``, as numpy
    fills it."""
    return _by_slice(np.nanpercentile, a, (q,), axis,
                     {"overwrite_input": overwrite_input}, lambda: np.nan)


def _by_slice(fn, a, args, axis, kw, fill):
    """fn on the slices along ``axis`` that hold a value (each reduced on its own by numpy:
    the same bits), ``fill()`` where a slice is all NaN."""
    a = np.asarray(a, float)
    empty = np.isnan(a).all(axis=axis)
    if not np.any(empty):
        return fn(a, *args, axis=axis, **kw)
    kw = dict(kw, overwrite_input=True) if "overwrite_input" in kw else kw  # a copy below
    filled = np.where(empty if axis is None else np.expand_dims(empty, axis), 0.0, a)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where(empty, fill(), fn(filled, *args, axis=axis, **kw))
    return out[()] if out.ndim == 0 else out
