"""The 5/50/95 % percentile bands of many rows, exactly numpy's numbers, several times faster.

:func:`percentile_bands` returns, for every row of a (times, runs) float64 array, what
``np.nanpercentile(row, [5, 50, 95])`` returns (linear interpolation over the non-NaN
values; NaN for an all-NaN row), bit for bit. numpy's linear method needs two order
statistics per percentile, of ranks kp = floor((n - 1) q) and kn = kp + 1 (kn = kp when
(n - 1) q reaches n - 1), and interpolates between them (:func:`_interpolate`, numpy's
``_lerp`` with numpy's gamma). Any algorithm that finds the same order statistics finds the
same values, so only how they are found changes.

How a row's order statistics are found (:func:`_row_order_stats`, numba, no GIL):

1. a sample of the row (some hundreds of values in blocks of 8 spread over it: the runs are
   independent in index order) gives, for each percentile, a bracket of values [lo, hi]
   that holds ranks kp and kn with high probability (the sample's order statistics some
   standard deviations of the sample rank either side of the target);
2. one pass counts the values below each bracket and at most its top (branchless, so
   vectorised), which gives the exact rank of each bracket in the row; a bracket that does
   not hold its ranks is replaced by the whole range (-inf, inf) and the row done again
   (exactness never depends on the sample, only the speed does);
3. a second pass copies the values inside the brackets (a few tenths of the row) in row
   order, and a selection (:func:`_select_ranks`) finds the ranks among them.

A value the sample holds more than once at a target (many runs sharing it exactly: in the
paper's campaign of 10^4 runs one value is 69 % of a row at t = 1 s, 34 % at 3 s, 16 % at
5 s, measured; the runs still in their first mode, presumably) is counted in pass 1 instead
of being copied: a rank among its copies is that value, and the ranks above it are found
among the rest.

What a selection cannot settle is left to numpy (status 2): a selected order statistic that
is a zero of a row holding both +0.0 and -0.0 (equal values with different bits: which one
lands on the rank is numpy's partition's business). +-inf are values like any other (the
interpolation then gives what numpy's gives, NaN for inf - inf).

The kernel compiles on first use and is cached on disk (``cache=True``); :func:`preload`
loads it (or compiles it) ahead of need, for a thread started while a campaign's chunks run.
"""

from __future__ import annotations

import math
import threading

import numba
import numpy as np

from .nan_reductions import nanpercentile

__all__ = ["PERCENTILES", "percentile_bands", "preload"]

#: the percentiles of a band, and their fractions computed as numpy computes them
PERCENTILES = (5, 50, 95)
_Q = np.true_divide(np.asarray(PERCENTILES), 100)

#: the bracket's half-width in standard deviations of the sample rank: 3 did one row in 1000
#: again on benchmarks/bench_bands.py's series and the paper's campaign (none at 3.5, 9 at
#: 2.5) and took 5-9 % less time than 3.5 (measured)
_SIGMAS = 3.0


def _sample_size(R: int) -> int:
    """Values sampled from a row of R: about (1.5 R)^(2/3) (608 for 10^4 runs). The sample's
    cost grows with its size, that of the values its brackets leave as R / sqrt(size); at
    10^4 runs 0.7, 1 and 1.5 times this size cost within 3 % of one another (measured)."""
    return int(min(R, max(64, round((1.5 * R) ** (2 / 3)))))


_opts = dict(cache=True, nogil=True, error_model="numpy")


@numba.njit(inline="always", error_model="numpy")
def _push(st, sp, a, b, wd, i0, i1, dep):  # pragma: no cover - compiled
    """A range left to select on the selection's stack ``st`` (its values d[a:b] in
    buffer ``wd``, the ranks ranks[i0:i1] sought there, at depth ``dep``); the new top."""
    st[sp, 0] = a
    st[sp, 1] = b
    st[sp, 2] = wd
    st[sp, 3] = i0
    st[sp, 4] = i1
    st[sp, 5] = dep
    return sp + 1

#: ranges of at most this many values are settled by counting (_select_ranks), and ranges
#: partitioned this many times over are heapsorted
_SMALL = 8
_MAX_DEPTH = 48


@numba.njit(**_opts)
def _heapsort(x, a, b):
    """Sort x[a:b] in place (the selection's guard against pathological pivots)."""
    n = b - a
    for start in range(n // 2 - 1, -1, -1):
        _sift(x, a, start, n)
    for end in range(n - 1, 0, -1):
        x[a], x[a + end] = x[a + end], x[a]
        _sift(x, a, np.int64(0), end)


@numba.njit(**_opts)
def _sift(x, a, root, n):
    while True:
        c = 2 * root + 1
        if c >= n:
            return
        if c + 1 < n and x[a + c] < x[a + c + 1]:
            c += 1
        if x[a + root] < x[a + c]:
            x[a + root], x[a + c] = x[a + c], x[a + root]
            root = c
        else:
            return


@numba.njit(**_opts)
def _sort_small(x, n):
    """Sort x[:n] in place by insertion (a handful of ranks)."""
    for i in range(1, n):
        v = x[i]
        j = i - 1
        while j >= 0 and x[j] > v:
            x[j + 1] = x[j]
            j -= 1
        x[j + 1] = v


@numba.njit(**_opts)
def _index(x, n, v):
    """The first i < n with x[i] == v (x[:n] holds v)."""
    for i in range(n):
        if x[i] == v:
            return i
    return -1


@numba.njit(**_opts)
def _select_ranks(src, hi, ranks, nr, vals, b1, b2, max_depth):
    """vals[i] = the value at sorted position ranks[i] (i < nr, ascending) of src[:hi], src
    left as it is (callers pass no literal ints: numba would compile a version for each).

    Quickselect on all the ranks at once, out of place: each range is partitioned from one
    buffer into another (b1, b2: scratch at least hi long, used at the same positions) into
    < pivot from its start, > pivot from its end, the pivot's equals counted between; no
    branch on the data and no load of a value just stored. A range of at most _SMALL values
    is settled by counting comparisons; one still to partition after ``max_depth``
    partitions (pathological pivots: _MAX_DEPTH) is heapsorted."""
    st = np.empty((nr + 1, 6), np.int64)  # pending ranges: lo, hi, buffer, ranks i0:i1, depth
    st[0, 0] = 0
    st[0, 1] = hi
    st[0, 2] = 0
    st[0, 3] = 0
    st[0, 4] = nr
    st[0, 5] = 0
    sp = 1
    while sp > 0:
        sp -= 1
        a = st[sp, 0]
        b = st[sp, 1]
        w = st[sp, 2]
        i0 = st[sp, 3]
        i1 = st[sp, 4]
        dep = st[sp, 5]
        s = src if w == 0 else (b1 if w == 1 else b2)
        n = b - a
        if n <= _SMALL:
            # the value of rank k is the x with #(< x) <= k < #(<= x): n^2 comparisons,
            # no branch on the data
            for i in range(n):
                x = s[a + i]
                lt = 0
                le = 0
                for j in range(n):
                    y = s[a + j]
                    lt += y < x
                    le += y <= x
                for r in range(i0, i1):
                    k = ranks[r] - a
                    if lt <= k < le:
                        vals[r] = x
            continue
        wd = 2 if w == 1 else 1
        d = b1 if wd == 1 else b2
        if dep > max_depth:
            for i in range(a, b):  # (loops: numba's slice copies compile slowly)
                d[i] = s[i]
            _heapsort(d, a, b)
            for i in range(i0, i1):
                vals[i] = d[ranks[i]]
            continue
        x = s[a]
        y = s[a + (n >> 1)]
        z = s[b - 1]
        if x > y:
            x, y = y, x
        if y > z:
            y = z
        p = x if x > y else y  # the median of the three
        # unsigned indices: no negative-index wraparound in the loop
        lu = np.uint64(a)
        ru = np.uint64(b - 1)
        au = np.uint64(a)
        for i in range(n):
            v = s[au + np.uint64(i)]
            d[lu] = v
            d[ru] = v
            lu += np.uint64(v < p)
            ru -= np.uint64(v > p)
        le = np.int64(lu)  # d[a:le] < p
        gs = np.int64(ru) + 1  # d[gs:b] > p, the ranks between hold p
        j = i0
        while j < i1 and ranks[j] < le:
            j += 1
        if j > i0:
            sp = _push(st, sp, a, le, wd, i0, j, dep + 1)
        while j < i1 and ranks[j] < gs:
            vals[j] = p
            j += 1
        if j < i1:
            sp = _push(st, sp, gs, b, wd, j, i1, dep + 1)


@numba.njit(**_opts)
def _ranks(n, q, kp, kn):
    """numpy's linear method: the two ranks interpolated between for fraction q[j] of n
    values (virtual index (n - 1) q; at or past the last index both are the last)."""
    for j in range(q.size):
        vi = (n - 1) * q[j]
        if vi >= n - 1:
            kp[j] = n - 1
            kn[j] = n - 1
        else:
            kp[j] = int(math.floor(vi))
            kn[j] = kp[j] + 1


@numba.njit(**_opts)
def _sample_positions(R, sample):
    """Where a row of R values is sampled: blocks of 8 consecutive values (a cache line: a
    strided sample of single values costs a miss each, measured 7 us a row for 512 values
    against about 1 us) at the middles of equal parts of the row, ``sample`` values in all
    (single values when the row is too short for the blocks)."""
    ms = max(1, min(sample, R))
    L = 8
    nb = ms // L
    if nb < 8 or nb * L * 4 > R:
        L = 1
        nb = ms
    pos = np.empty(nb * L, np.int64)
    step = R / nb
    for b in range(nb):  # (no integer division: slow)
        st = min(max(int((b + 0.5) * step) - L // 2, 0), R - L)
        for i in range(L):
            pos[b * L + i] = st + i
    return pos


@numba.njit(**_opts)
def _sample_brackets(row, q, pos, sigmas, samp, b1, b2, lo, hi):
    """lo[j], hi[j]: order statistics of the sample of the row at ``pos``, about ``sigmas``
    standard deviations of the sample rank below and above fraction q[j] of it (-inf / inf
    past its ends, or when every sampled value is NaN). Returns the sample's value at the
    fraction q[j] that it holds most often, if more than once, else NaN: a value many runs
    share exactly (the runs of the paper that never leave their mode), which the row's
    passes then count instead of copying (:func:`_row_order_stats`)."""
    for j in range(pos.size):  # the loads first, independent of one another (misses)
        samp[j] = row[pos[j]]
    ns = np.int64(0)  # (not a literal 0: numba would compile its callees for one)
    for j in range(pos.size):  # then the NaN out
        v = samp[j]
        samp[ns] = v
        ns += v == v
    nq = q.size
    il = np.empty(nq, np.int64)
    ih = np.empty(nq, np.int64)
    ic = np.empty(nq, np.int64)
    rk = np.empty(3 * nq, np.int64)
    m = np.int64(0)
    for j in range(nq):
        c = q[j] * (ns - 1)
        d = max(sigmas * math.sqrt(ns * q[j] * (1.0 - q[j])) + 2.0, 0.0)  # lo <= hi
        il[j] = int(math.floor(c - d))
        ih[j] = int(math.ceil(c + d))
        ic[j] = min(max(int(round(c)), 0), ns - 1)
        if 0 <= il[j] < ns:
            rk[m] = il[j]
            m += 1
        if 0 <= ih[j] < ns:
            rk[m] = ih[j]
            m += 1
        if ns > 0:
            rk[m] = ic[j]
            m += 1
    rs = np.empty(max(m, 1), np.int64)
    for i in range(m):
        rs[i] = rk[i]
    _sort_small(rs, m)
    rv = np.empty(max(m, 1))
    if m:
        _select_ranks(samp, ns, rs, m, rv, b1, b2, np.int64(_MAX_DEPTH))
    for j in range(nq):
        lo[j] = -np.inf if il[j] < 0 else rv[_index(rs, m, il[j])]
        hi[j] = np.inf if ih[j] >= ns else rv[_index(rs, m, ih[j])]
    tie = np.nan
    most = 1
    for j in range(nq if ns > 0 else 0):
        x = rv[_index(rs, m, ic[j])]
        k = 0
        for i in range(ns):
            k += samp[i] == x
        if k > most:
            most = k
            tie = x
    return tie


@numba.njit(**_opts)
def _row_order_stats(row, q, pos, sigmas, samp, cand, b1, b2, res, full):
    """The order statistics of ranks kp[j], kn[j] of the non-NaN values of ``row`` into
    res[2 j], res[2 j + 1] (three fractions q); returns (n non-NaN, status): 0 done, 1 all
    NaN, 2 left to numpy (a zero of a row with zeros of both signs at a selected rank), 3 a
    bracket missed its ranks (do it again with ``full``: every bracket (-inf, inf))."""
    R = row.size
    lo = np.empty(3)
    hi = np.empty(3)
    tie = np.nan
    if full:
        for j in range(3):
            lo[j] = -np.inf
            hi[j] = np.inf
    else:
        tie = _sample_brackets(row, q, pos, sigmas, samp, b1, b2, lo, hi)
    # disjoint groups, in increasing order: the brackets sorted by lo, overlapping ones
    # merged; unused groups (NaN bounds) count nothing and hold nothing
    order = np.empty(3, np.int64)
    for j in range(3):  # argsort of three by insertion
        i = j
        while i > 0 and lo[order[i - 1]] > lo[j]:
            order[i] = order[i - 1]
            i -= 1
        order[i] = j
    gl = np.empty(3)
    gh = np.empty(3)
    for j in range(3):
        gl[j] = np.nan
        gh[j] = np.nan
    grp = np.empty(3, np.int64)
    G = 0
    for ii in range(3):
        j = order[ii]
        if G > 0 and lo[j] <= gh[G - 1]:
            gh[G - 1] = max(gh[G - 1], hi[j])
        else:
            gl[G] = lo[j]
            gh[G] = hi[j]
            G += 1
        grp[j] = G - 1
    # the shared value, if it is inside a group (else none: NaN equals nothing)
    tg = -1
    for g in range(G):
        if gl[g] <= tie <= gh[g]:
            tg = g
    if tg < 0:
        tie = np.nan
    L0, L1, L2 = gl[0], gl[1], gl[2]
    H0, H1, H2 = gh[0], gh[1], gh[2]
    # pass 1: NaN, values below each group and at most its top, below the shared value and
    # equal to it; the flag of each value (inside a group, not the shared value) kept for
    # pass 2 in b1's bytes (free until the selection)
    fl = b1.view(np.uint8)
    bt = 0
    et = 0
    nan = 0
    c0 = 0
    c1 = 0
    c2 = 0
    e0 = 0
    e1 = 0
    e2 = 0
    for i in range(R):
        v = row[i]
        x0 = v < L0
        x1 = v < L1
        x2 = v < L2
        y0 = v <= H0
        y1 = v <= H1
        y2 = v <= H2
        xt = v < tie
        yt = v == tie
        bt += xt
        et += yt
        nan += v != v
        c0 += x0
        c1 += x1
        c2 += x2
        e0 += y0
        e1 += y1
        e2 += y2
        fl[i] = np.int8((y0 + y1 + y2) - (x0 + x1 + x2) - yt)
    n = R - nan
    if n == 0:
        return 0, 1
    below = (c0, c1, c2)
    upto = (e0, e1, e2)
    kp = np.empty(3, np.int64)
    kn = np.empty(3, np.int64)
    _ranks(n, q, kp, kn)
    for j in range(3):
        g = grp[j]
        if not (below[g] <= kp[j] and upto[g] > kn[j]):
            return n, 3
    # pass 2: the values inside the groups, in row order
    pc = np.uint64(0)
    for i in range(R):
        cand[pc] = row[i]
        pc += np.uint64(fl[i])
    # in sorted order the groups follow one another: rank k of the row, in group g, is at
    # k - below[g] + (the sizes of the groups before g), less the shared values if k is
    # above them; a rank among them is the shared value
    off = np.zeros(4, np.int64)
    for g in range(G):
        off[g + 1] = off[g] + upto[g] - below[g] - (et if g == tg else 0)
    rk = np.empty(6, np.int64)
    shared = np.zeros(6, np.bool_)
    nr = np.int64(0)  # (not a literal: see _sample_brackets)
    for i in range(6):
        j = i >> 1
        k = kp[j] if i % 2 == 0 else kn[j]
        g = grp[j]
        rk[i] = k - below[g] + off[g]
        if g == tg and k >= bt:
            if k < bt + et:
                shared[i] = True
            else:
                rk[i] -= et
        nr += not shared[i]
    rs = np.empty(max(nr, 1), np.int64)
    m = np.int64(0)
    for i in range(6):
        if not shared[i]:
            rs[m] = rk[i]
            m += 1
    _sort_small(rs, nr)
    rv = np.empty(max(nr, 1))
    if nr:
        _select_ranks(cand, np.int64(pc), rs, nr, rv, b1, b2, np.int64(_MAX_DEPTH))
    for j in range(6):
        res[j] = tie if shared[j] else rv[_index(rs, nr, rk[j])]
    zero = False
    for j in range(6):
        zero |= res[j] == 0.0
    if zero:
        pos = 0
        neg = 0
        for i in range(R):
            v = row[i]
            z = v == 0.0
            sb = np.signbit(v)
            neg += z & sb
            pos += z & (not sb)
        if pos > 0 and neg > 0:
            return n, 2
    return n, 0


@numba.njit(**_opts)
def _order_stats(a, q, sample, sigmas, force_full, out, nn, status):
    """Rows of ``a`` (times, runs; C order): out[t] = the six order statistics of row t
    (:func:`_row_order_stats`), nn[t] its non-NaN count, status[t] 0, 1 (all NaN) or 2
    (numpy's), plus 4 where the sample's brackets missed and the row was done again.
    ``force_full``: every row with the brackets (-inf, inf) (tests)."""
    T, R = a.shape
    pos = _sample_positions(R, sample)
    samp = np.empty(pos.size)
    cand = np.empty(R + 1)
    b1 = np.empty(R + 1)
    b2 = np.empty(R + 1)
    for t in range(T):
        n, s = _row_order_stats(a[t], q, pos, sigmas, samp, cand, b1, b2, out[t], force_full)
        again = s == 3
        if again:
            n, s = _row_order_stats(a[t], q, pos, sigmas, samp, cand, b1, b2, out[t], again)
        nn[t] = n
        status[t] = s + (4 if again else 0)


def _interpolate(n: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """numpy's linear interpolation (``_lerp``) between the order statistics ``lo`` and
    ``hi`` (times, 3) of rows of ``n`` values, with gamma as numpy's ``_quantile`` computes
    it: the virtual index (n - 1) q minus its floor, or minus -1 where it reaches the last
    index (n = 1: numpy takes index -1 then, so gamma is 1, which matters for -0.0)."""
    virtual = (n - 1)[:, None] * _Q[None, :]
    previous = np.floor(virtual)
    previous[virtual >= (n - 1)[:, None]] = -1
    gamma = virtual - previous
    diff = hi - lo
    out = lo + diff * gamma
    np.subtract(hi, diff * (1 - gamma), out=out, where=gamma >= 0.5)
    return out


def percentile_bands(a: np.ndarray, axis: int = 1) -> np.ndarray:
    """(times, 3): ``np.nanpercentile(a, [5, 50, 95], axis=axis).T`` (the same bits) for a
    2-D float64 array of (times, runs) (``axis`` 1) or (runs, times) (``axis`` 0, copied to
    (times, runs)); ``a`` is not modified."""
    a = np.asarray(a)
    if a.ndim != 2 or a.dtype != np.float64 or axis not in (0, 1) or a.shape[axis] == 0:
        raise ValueError("percentile_bands: a 2-D float64 array with runs along axis 0 or 1")
    return _bands(np.ascontiguousarray(a.T if axis == 0 else a))[0]


def _bands(a: np.ndarray, force_full: bool = False, sample: int | None = None,
           sigmas: float = _SIGMAS) -> tuple[np.ndarray, np.ndarray]:
    """:func:`percentile_bands` of a C-ordered (times, runs) array, and the kernel's status
    of each row (:func:`_order_stats`: 4 added where a row was done again, 2 numpy's)."""
    T, R = a.shape
    if sample is None:
        sample = _sample_size(R)
    stats = np.empty((T, 6))
    n = np.empty(T, np.int64)
    status = np.zeros(T, np.int8)
    _order_stats(a, _Q, int(sample), float(sigmas), bool(force_full), stats, n, status)
    with np.errstate(invalid="ignore", over="ignore"):
        out = _interpolate(n, stats[:, 0::2], stats[:, 1::2])
    out[(status & 3) == 1] = np.nan
    left = np.flatnonzero((status & 3) == 2)
    if left.size:
        with np.errstate(invalid="ignore"):
            for t in left:
                out[t] = nanpercentile(a[t], PERCENTILES)
    return out, status


_loaded = threading.Event()
_load_lock = threading.Lock()


def preload() -> None:
    """Load the compiled kernel from numba's disk cache (compile it the first time), so
    that the first :func:`percentile_bands` does not wait for it. Idempotent and
    thread-safe; meant for a thread started while a campaign's chunks run
    (:func:`mjftc.report.campaign_figures._preload`). Measured in a new process: a cache
    load 0.02-0.04 s where numba is already set up (a campaign's kernel loaded), 0.45 s
    where it is numba's first function; the compile about 7 s (docs/PERFORMANCE.md)."""
    if _loaded.is_set():
        return
    with _load_lock:
        if not _loaded.is_set():
            percentile_bands(np.zeros((1, 8)))
            _loaded.set()
