"""``summary.json`` of a campaign: the committed store reduced in run order (a new
campaign's chunks reduced as they come, :class:`Record`: the same numbers).

Only committed chunks count (a killed chunk may have left stale regions). Everything over
time is computed in one pass over the record, one time chunk of the store (all runs) in
memory at a time; sums run over the runs in run order, so every bit of the summary is
independent of the chunk size, worker count and executor. The statistics are those of
:mod:`mjftc.analysis.statistics`.
"""

from __future__ import annotations

import contextvars
import json
import math
import threading
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import tomllib

from .. import provenance
from ..analysis.statistics import (
    Z95,
    _is_linear,
    _percentile_bands,
    describe,
    exact_error_moment,
    transient_occupancy,
)
from ..io import atomic_write_text
from ..scenario.schema import scenario_from_dict
from . import storage as st

__all__ = ["summarize", "compute_summary", "summary_of", "Record", "beside_bands"]

_BESIDE_BANDS: contextvars.ContextVar = contextvars.ContextVar("mjftc_beside_bands",
                                                               default=(None, None))


@contextmanager
def beside_bands(fn, then=None):
    """Within the block, a new campaign's summary (:class:`Record`) calls ``fn(summary)``,
    every key filled but "bands", while its percentile bands are computed on two threads:
    what needs no band (figures) is done then, beside them. Every summary calls
    ``then(summary)``, if given, as soon as the bands are in (on another thread while
    ``fn`` runs) and before summary.json is written: what needs them starts then."""
    token = _BESIDE_BANDS.set((fn, then))
    try:
        yield
    finally:
        _BESIDE_BANDS.reset(token)


def summarize(out: Path, problem=None, record: Record | None = None) -> dict:
    """Reduce the committed store in run order; write ``out/summary.json``. ``record``:
    the campaign's chunks as this process computed them (:class:`Record`), reduced instead
    of reading the record back when it holds every committed chunk."""
    summary = compute_summary(out, problem, record)
    text = json.dumps(_jsonable(summary), indent=1) + "\n"
    atomic_write_text(Path(out) / "summary.json", text, durable=False)  # derived from the store
    return summary


def compute_summary(out: Path, problem=None, record: Record | None = None) -> dict:
    """The summary of the committed chunks of the campaign in ``out``, written nowhere
    (``mjftc report`` of an unfinished campaign reads it)."""
    out = Path(out)
    led = st.open_ledger(out)
    # the record read chunk file by chunk file (2-3x less CPU than through zarr, measured)
    grp = st.ChunkFiles(out, led.layout, mode="r")
    attrs = dict(grp.attrs)
    if problem is None:
        from ..scenario.assemble import build_problem

        problem = build_problem(scenario_from_dict(tomllib.loads(attrs["scenario_toml"]),
                                                   "campaign scenario"))
    return summary_of(grp, attrs, led, problem, record)


def summary_of(grp, attrs: dict, led: st.Ledger, pb, record: Record | None = None) -> dict:
    """The summary of the committed chunks of ``led`` in the arrays of ``grp`` (a zarr group
    of a campaign store, or anything indexed the same way: a sweep's point,
    :mod:`.sweep_store`), with the store's attributes ``attrs`` and the problem ``pb``."""
    lay = led.layout
    sel = _committed(led)
    n = int(sel.sum())
    T = lay.n_time
    t = np.arange(T) * lay.record_step
    use = record is not None and n > 0 and record.covers(led)
    if use:  # the bands on two threads while this thread computes the rest
        return _with_bands_started(record, grp, attrs, led, pb, sel, n, t)
    return _assemble(grp, attrs, led, pb, sel, n, t, _time_pass(grp, lay, sel, n))


def _with_bands_started(record, grp, attrs, led, pb, sel, n, t) -> dict:
    with ThreadPoolExecutor(2) as pool:
        tp = record.time_pass(pool)
        return _assemble(grp, attrs, led, pb, sel, n, t, tp, record)


def _assemble(grp, attrs: dict, led: st.Ledger, pb, sel: np.ndarray, n: int, t: np.ndarray,
              tp: dict, record: Record | None = None) -> dict:
    """The summary from the time pass ``tp`` (its "bands" a callable returning them when
    they are being computed elsewhere: called last, the keys kept in their order)."""
    lay = led.layout
    summary = _header(attrs, led, n)
    summary.update(_run_statistics(grp, sel, n, lay.metric_names))
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = tp["s1"] / tp["cnt"]
        var = (tp["s2"] - tp["cnt"] * mean**2) / (tp["cnt"] - 1)
        std = np.sqrt(np.maximum(var, 0.0))
        half = Z95 * std / np.sqrt(tp["cnt"])
        occ_frac = tp["occ_t"] / tp["nocc"][:, None]
    summary["e2_t"] = {
        "t": t.tolist(), "mean": mean.tolist(), "std": std.tolist(),
        "ci95_low": (mean - half).tolist(), "ci95_high": (mean + half).tolist(),
        "n": tp["cnt"].astype(int).tolist(),
        "definition": "pointwise mean of ||e(t)||^2 over runs, normal-approximation 95 % CI",
    }
    summary["bands"] = None  # filled last (its place in the key order kept)
    summary["occupancy"] = _occupancy(pb, grp, sel, n, lay.n_modes, t, occ_frac)
    summary["exact_second_moment"] = _exact_moment(pb, t, mean, half)
    if not pb.idealised and lay.believed and n:
        counts = (record.wrong, record.valid) if record is not None else None
        summary["flight_computer"] = _told(pb, grp, sel, n, lay, counts)
    beside, then = _BESIDE_BANDS.get()
    if callable(tp["bands"]):  # being computed on other threads
        # filled (and ``then`` told) by a thread of its own as soon as they are in, while
        # this one does what needs no band
        got: list = []
        filler = threading.Thread(target=_fill_bands, args=(summary, tp["bands"], then, got),
                                  name="mjftc-bands", daemon=True)
        filler.start()
        if beside is not None:
            beside(summary)
        filler.join()
        if got:
            raise got[0]
    else:
        _fill_bands(summary, lambda: tp["bands"], then)
    return summary


def _fill_bands(summary: dict, bands, then, errors: list | None = None) -> None:
    """summary["bands"] from ``bands()`` (which may wait for them), then ``then(summary)``;
    an exception is put in ``errors`` when given (a thread's), raised otherwise."""
    try:
        summary["bands"] = {"percentiles": [5, 50, 95], "units": {"attitude": "rad"},
                            **{k_: v.tolist() for k_, v in bands().items()}}
        if then is not None:
            then(summary)
    except BaseException as exc:
        if errors is None:
            raise
        errors.append(exc)


def _told(pb, grp, sel: np.ndarray, n: int, lay: st.CampaignLayout,
          counts: tuple[np.ndarray, np.ndarray] | None = None) -> dict:
    """What the computer was told ([sensors], [mode_information]) and how often its mode was
    wrong: per run, the fraction of the record samples (before any divergence) at which
    believed_t differs from mode_t; mean, 95 % CI (normal approximation) and max over runs."""
    sc = pb.scenario
    # a Record's counts of all runs (integers: the same numbers), or read from the store
    wrong, valid = counts if counts is not None else _told_counts(grp, sel, n, lay)
    frac = wrong / np.maximum(valid, 1)
    m = float(frac.mean())
    half = float(Z95 * frac.std(ddof=1) / np.sqrt(n)) if n > 1 else math.nan
    mi, sens = sc.mode_information, sc.sensors
    return {"mode_information": mi.kind, "delay": mi.delay, "delay_units": "s",
            "sensors": sens.model, "delay_samples": int(sens.delay_samples),
            "wrong_mode_fraction": {"mean": m, "ci95_low": m - half, "ci95_high": m + half,
                                    "max": float(frac.max()), "n": n},
            "definition": "per run, the fraction of record samples at which the mode the "
                          "computer believed (believed_t) is not the chain's (mode_t)"}


def _told_counts(grp, sel: np.ndarray, n: int, lay: st.CampaignLayout):
    """Per selected run, the record samples at which believed_t differs from mode_t, and
    the valid samples (before any divergence), one time block of the store at a time."""
    idx = np.flatnonzero(sel)
    wrong = np.zeros(n)
    valid = np.zeros(n)
    for t0 in range(0, lay.n_time, lay.time_chunk):
        t1 = min(lay.n_time, t0 + lay.time_chunk)
        md = np.asarray(grp["mode_t"][:, t0:t1])
        bl = np.asarray(grp["believed_t"][:, t0:t1])
        if n != lay.n_runs:
            md, bl = md[idx], bl[idx]
        ok = md >= 0
        wrong += ((bl != md) & ok).sum(axis=1)
        valid += ok.sum(axis=1)
    return wrong, valid


def _committed(led: st.Ledger) -> np.ndarray:
    """Mask over runs of the committed chunks."""
    lay = led.layout
    sel = np.zeros(lay.n_runs, bool)
    for c in led.completed:
        lo, hi = lay.bounds(c)
        sel[lo:hi] = True
    return sel


def _header(attrs: dict, led: st.Ledger, n: int) -> dict:
    lay = led.layout
    return {
        # the version that wrote this summary; the command that ran the campaign (the one
        # summarising it now, or the store's, which created it)
        "mjftc_version": provenance.version(),
        "command": provenance.command() or attrs.get("command"),
        "scenario": attrs.get("scenario_name"), "scenario_hash": led.scenario_hash,
        "seed": led.seed, "runs": lay.n_runs, "runs_completed": n,
        "complete": bool(n == lay.n_runs), "horizon": attrs.get("horizon"),
        "record_step": lay.record_step,
        "statistics": "mean, std (ddof=1), 5/50/95 percentiles over runs with a finite value "
                      "(n); ci95 = mean +- 1.96 std/sqrt(n) (normal approximation)",
        "metrics_grid": "per-run metrics are computed from the decimated record "
                        f"(every {lay.record_step:g} s), not from every control sample",
        "error_definition": "e = [x - xhat; g - ghat] at the control samples; ||e||^2 = "
                            "||x - xhat||^2 + ||g - ghat||^2",
    }


def _run_statistics(grp, sel: np.ndarray, n: int, metric_names) -> dict:
    """Per-run scalars: divergence, the metrics, switches and int ||e||^2 dt."""
    out: dict = {}
    div = np.asarray(grp["diverged"][...])[sel]
    out["diverged"] = {"count": int(div.sum()), "fraction": float(div.mean()) if n else None}
    mets = np.asarray(grp["metrics"][...])[sel]
    out["metrics"] = {name: describe(mets[:, j]) for j, name in enumerate(metric_names)}
    del mets
    out["switches"] = describe(np.asarray(grp["switches"][...])[sel].astype(float))
    ise = np.asarray(grp["ise_e"][...])[sel]
    out["ise_e"] = {**describe(ise), "units": "s",
                    "definition": "int_0^T ||e||^2 dt, trapezoid rule on the record"}
    return out


class Record:
    """What :func:`_time_pass` takes from the record, gathered from the chunks as the
    campaign computes them (in the process that writes the store), so that its summary
    does not read the record back: the sums of ||e||^2 and its square in run order (the
    chunks are added in run order whatever order they finish in: out-of-order ones wait),
    the mode counts, and the series of the percentile bands (||e|| and each attitude
    axis, one (times, runs) array each, filled chunk by chunk). The same numbers as the
    store's pass, bit for bit (the same element-wise operations, the same sequential sums
    over the runs; tested).

    Held only when the series fit in storage.BLOCK_MEMORY (:meth:`fits`: the summary's
    budget for the record in memory; 10^4 runs of the paper hold 305 MiB), and used only
    when it holds every committed chunk (not after ``--resume``)."""

    def __init__(self, lay: st.CampaignLayout, told: bool = False):
        T, M = lay.n_time, lay.n_modes
        self.lay = lay
        self.s1, self.s2, self.cnt, self.nocc = (np.zeros(T) for _ in range(4))
        self.occ_t = np.zeros((T, M))
        self.told = told
        self.wrong = np.zeros(lay.n_runs)
        self.valid = np.zeros(lay.n_runs)
        self.chunks: set[int] = set()
        self._next = 0  # the next chunk in run order whose ||e||^2 joins the sums
        self._waiting: dict[int, np.ndarray] = {}
        # the series of the bands, (times, runs) each
        self._series = [np.empty((T, lay.n_runs)) for _ in range(len(lay.axes) + 1)]
        self._touch = _first_touch(self._series)

    @staticmethod
    def fits(lay: st.CampaignLayout) -> bool:
        return lay.n_runs * lay.n_time * (len(lay.axes) + 1) * 8 <= st.BLOCK_MEMORY

    def covers(self, led: st.Ledger) -> bool:
        return self.chunks == set(led.completed) and self._next == self.lay.n_chunks

    def add(self, c: int, data: dict) -> None:
        """Chunk ``c``'s arrays (:func:`mjftc.campaign.runner.chunk_arrays`)."""
        if self._touch is not None:
            self._touch.join()
            self._touch = None
        lo, hi = self.lay.bounds(c)
        ex, eg = data["state_error_norm"], data["fault_error_norm"]
        e2 = ex * ex + eg * eg
        ok = np.isfinite(e2)
        self.cnt += ok.sum(axis=0)
        self._waiting[c] = np.where(ok, e2, 0.0)
        del ok
        with np.errstate(invalid="ignore"):
            en = np.sqrt(e2)
        att = data["attitude"]
        self._series[0][:, lo:hi] = en.T
        for j in range(att.shape[2]):
            self._series[j + 1][:, lo:hi] = att[:, :, j].T
        del en
        md = data["mode_t"]
        for i in range(self.lay.n_modes):
            self.occ_t[:, i] += (md == i).sum(axis=0)
        okm = md >= 0
        self.nocc += okm.sum(axis=0)
        if self.told:
            self.wrong[lo:hi] = ((data["believed_t"] != md) & okm).sum(axis=1)
            self.valid[lo:hi] = okm.sum(axis=1)
        self.chunks.add(int(c))
        while self._next in self._waiting:
            ez = self._waiting.pop(self._next)
            # the sums so far as the first row: numpy reduces axis 0 of a C-ordered block
            # row after row, so the runs are added one after another as in _time_pass
            buf = np.empty((ez.shape[0] + 1, ez.shape[1]))
            buf[0] = self.s1
            buf[1:] = ez
            self.s1 = np.add.reduce(buf, axis=0)
            buf[0] = self.s2
            np.multiply(ez, ez, out=buf[1:])
            self.s2 = np.add.reduce(buf, axis=0)
            self._next += 1

    def time_pass(self, pool) -> dict:
        """What :func:`_time_pass` returns, for all the runs, but its "bands": a callable
        that waits for them, computed meanwhile on ``pool`` (two threads: the bands'
        kernel, like numpy's partition, releases the GIL, so the rest of the summary, the
        exact moment's 0.3 s above all, runs beside them); the series are released."""
        names = ["error_norm"] + [f"attitude.{a}" for a in self.lay.axes]
        # the same order statistics as _time_pass's (the same bits; numpy's, below
        # statistics.BANDS_MIN_RUNS runs, partitions the series in place)
        futs = [pool.submit(_percentile_bands, a, True, 1) for a in self._series]
        self._series = []

        def bands() -> dict:
            got = dict(zip(names, (f.result() for f in futs), strict=True))
            # in _time_pass's order (the order of the keys of summary.json)
            return {k: got[k] for k in [*names[1:], names[0]]}

        return {"s1": self.s1, "s2": self.s2, "cnt": self.cnt, "occ_t": self.occ_t,
                "nocc": self.nocc, "bands": bands}


def _first_touch(arrays: list[np.ndarray]) -> threading.Thread:
    """A thread writing every page of ``arrays`` once (their values are overwritten later).

    Memory a process touches for the first time costs about 3-4 ms per MB on this kind of VM
    (the host backs the page then; docs/PERFORMANCE.md), 1.1 CPU-s for the 320 MB of a
    10^4-run record, which the first chunk's :meth:`Record.add` paid on the main thread
    while both chunk threads ran. Started when the campaign begins, it pays them while the
    chunk threads load the kernel (Python, one core busy): numpy's fill releases the GIL."""
    def touch():
        for a in arrays:
            a.fill(0.0)

    th = threading.Thread(target=touch, name="mjftc-record", daemon=True)
    th.start()
    return th


def _time_pass(grp, lay: st.CampaignLayout, sel: np.ndarray, n: int) -> dict:
    """Sums of ||e||^2 and its square, mode counts and percentile bands over time.

    One pass over the record, one time chunk of the store (all runs) in memory at a time:
    the store's time chunk is what fits in storage.BLOCK_MEMORY (the whole record up to
    about 7000 runs). Sums run over the runs in run order, so every bit of the result is
    independent of --chunk.
    """
    T = lay.n_time
    idx = np.flatnonzero(sel)
    tb = lay.time_chunk
    s1 = np.zeros(T)
    s2 = np.zeros(T)
    cnt = np.zeros(T)
    occ_t = np.zeros((T, lay.n_modes))
    nocc = np.zeros(T)
    bands = {f"attitude.{a}": np.full((T, 3), np.nan) for a in lay.axes}
    bands["error_norm"] = np.full((T, 3), np.nan)

    def rows(a):  # the committed runs (no copy when all are)
        return a if n == lay.n_runs else a[idx]

    for t0 in range(0, T, tb) if n else ():
        t1 = min(T, t0 + tb)
        ex = rows(np.asarray(grp["state_error_norm"][:, t0:t1]))
        eg = rows(np.asarray(grp["fault_error_norm"][:, t0:t1]))
        e2 = ex * ex + eg * eg
        del ex, eg
        ok = np.isfinite(e2)
        cnt[t0:t1] = ok.sum(axis=0)
        ez = np.where(ok, e2, 0.0)
        # sequential in run order: numpy reduces axis 0 of a C-ordered block row after row
        # into the output (the same additions as a loop over the runs from 0.0, since
        # ez >= 0 has no -0.0; bit-identical, measured), one call instead of 2 R
        s1[t0:t1] = np.add.reduce(ez, axis=0)
        ez *= ez
        s2[t0:t1] = np.add.reduce(ez, axis=0)
        del ez, ok
        with np.errstate(invalid="ignore"):
            en = np.sqrt(e2)
        del e2
        md = rows(np.asarray(grp["mode_t"][:, t0:t1]))
        for i in range(lay.n_modes):
            occ_t[t0:t1, i] = (md == i).sum(axis=0)
        nocc[t0:t1] = (md >= 0).sum(axis=0)
        del md
        att = rows(np.asarray(grp["attitude"][:, t0:t1, :]))
        # the bands release the GIL: two series at a time on two threads (with numpy's
        # partition 1.09 s -> 0.61 s for four series of 10^4 runs x 1001 times, measured)
        names = ["error_norm"] + [f"attitude.{a}" for a in lay.axes]
        series = [en] + [att[:, :, j] for j in range(len(lay.axes))]
        with ThreadPoolExecutor(2) as pool:
            # each series copied to (times, runs), the rows the bands' kernel reads (and
            # numpy partitions in place without its strided buffering: the same order
            # statistics, the same bits, 15 % less CPU with the copy, 0.197 -> 0.169 s for
            # 10^4 runs x 599 times, measured)
            bands_of = lambda a: _percentile_bands(  # noqa: E731
                np.ascontiguousarray(a.T), overwrite=True, axis=1)
            for name, b in zip(names, pool.map(bands_of, series), strict=True):
                bands[name][t0:t1] = b
        del att, en, series
    return {"s1": s1, "s2": s2, "cnt": cnt, "occ_t": occ_t, "nocc": nocc, "bands": bands}


def _occupancy(pb, grp, sel: np.ndarray, n: int, n_modes: int, t: np.ndarray,
               occ_frac: np.ndarray) -> dict:
    """Mode occupancy of the runs against the chain's distribution."""
    gen = pb.system.generator
    pt, frac_exp = transient_occupancy(pb, t)
    tim = np.asarray(grp["time_in_mode"][...])[sel] / pb.horizon
    mean_f = tim.mean(axis=0) if n else np.full(n_modes, np.nan)
    sd_f = tim.std(axis=0, ddof=1) if n > 1 else np.zeros(n_modes)
    se = sd_f / math.sqrt(max(n, 1))
    with np.errstate(invalid="ignore", divide="ignore"):
        z = (mean_f - frac_exp) / se
    return {
        "modes": list(range(1, n_modes + 1)),
        "time_fraction_mean": mean_f.tolist(), "time_fraction_se": se.tolist(),
        "time_fraction_ci95": [(mean_f - Z95 * se).tolist(), (mean_f + Z95 * se).tolist()],
        "expected_time_fraction": frac_exp.tolist(),
        "stationary": gen.stationary().tolist(),
        "z_score": [None if not math.isfinite(x) else float(x) for x in z],
        "definition": "fraction of [0, T] spent in each mode, mean over runs; expected = "
                      "(1/T) int_0^T p0^T expm(Pi s) ds (transient mean)",
        "fraction_at_t": occ_frac.tolist(), "expected_at_t": pt.tolist(),
    }


def _exact_moment(pb, t: np.ndarray, mean: np.ndarray, half: np.ndarray) -> dict:
    """The exact second moment of the linear error dynamics against the runs' mean, where
    it applies."""
    if not _is_linear(pb, t):
        return {"available": False,
                "note": "not a linear scenario (f != 0 or g not constant): no exact second "
                        "moment"}
    try:
        exact = exact_error_moment(pb, t)
    except ImportError:
        return {"available": False,
                "note": "mjftc.design.certify.second_moments is not available"}
    d = mean - exact
    inside = (exact >= mean - half) & (exact <= mean + half)
    scale = max(float(np.max(np.abs(exact))), 1e-300)
    return {
        "available": True, "exact_mean": exact.tolist(), "difference": d.tolist(),
        "max_abs_difference": float(np.nanmax(np.abs(d))),
        "max_difference_over_max_exact": float(np.nanmax(np.abs(d)) / scale),
        "fraction_of_times_exact_inside_ci95": float(np.mean(inside)),
        "note": "continuous-time coupled moment equations of e' = M_r e; the campaign "
                "runs the sampled-data observer (first-order accurate in Ts)",
        "applies": _moment_applies(pb),
    }


def _moment_applies(pb) -> dict:
    """Whether the simulated error is the autonomous e' = M_r e the exact moment solves. The
    flight computer takes a switch at the next sample; until then its model is the old
    mode's, and where the plant's A, B, C or F change with the mode the error is driven by
    (A_i - A_j) x + (B_i - B_j) u + ..., which the moment omits (measured: the Monte Carlo
    mean 8 % above it at t = 1 s, 4.6 standard errors, once e has decayed; docs/DECISIONS).
    Nor is it with sensor noise or delay, or a mode the computer learns late or never."""
    sc = pb.scenario
    if sc.mode_information.kind != "known":
        return {"exactly": False, "why": f"mode_information = '{sc.mode_information.kind}': "
                "the computer runs the gains of the mode it believes, not the chain's, for "
                "the detection delay after each switch (delayed) or for ever (unknown); the "
                "exact moment is for the true mode's gains"}
    if sc.sensors.model != "ideal" or sc.sensors.delay_samples:
        return {"exactly": False, "why": f"sensors = '{sc.sensors.model}' with delay_samples "
                f"= {sc.sensors.delay_samples}: measurement noise or delay drive the error, "
                "which the exact moment omits"}
    sysm = pb.system
    moving = [nm for nm in ("A", "B", "C", "F")
              if not np.array_equal(getattr(sysm, nm), getattr(sysm, nm)[:1].repeat(
                  sysm.n_modes, axis=0))]
    if not moving:
        return {"exactly": True, "why": "the plant's A, B, C, F are the same in every mode: "
                "between a switch and the next sample the error stays autonomous"}
    return {"exactly": False, "why": f"{', '.join(moving)} change with the mode: between a "
            "switch and the next sample the observer's model is the old mode's and the "
            "error is driven by the state and the input, which the exact moment omits "
            "(expect the Monte Carlo mean above it once e has decayed)"}


def _jsonable(o):
    if isinstance(o, dict):
        return {k: _jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_jsonable(v) for v in o]
    if isinstance(o, float) and not math.isfinite(o):
        return None
    if isinstance(o, np.generic):
        return _jsonable(o.item())
    return o
