"""Monte Carlo campaigns: chunked, resumable, identical whatever the chunking or executor.

Run i of a campaign with seed s draws everything random (initial mode, x0 perturbation,
parameters, the exact CTMC mode path) from its own generator ``run_rng(s, i)``
(:mod:`mjftc.model.markov`), and the kernel computes each run independently of its batch, so
every stored number of run i is the same bit for bit for any chunk size, worker count or
executor. Chunks are committed to the store as they finish (:mod:`.storage`); the
reductions of ``summary.json`` read the store afterwards in run order, never in completion
order.

What a campaign computes, and on which grid
-------------------------------------------
The kernel records every ``record_every`` control samples (default: every 10 ms, i.e. 10 at
1 kHz), and *all* per-run metrics of a campaign (the metrics of ``mjftc simulate``,
:func:`mjftc.metrics.run_metrics`) are computed from that decimated record: settling times
have the record step as resolution, RMS values are over the decimated samples. Mode
occupancy and switch counts are exact (from the sampled path). The estimation error is
``e = [x - xhat; g - ghat]`` at the control samples, ``||e||^2 = ||x - xhat||^2 +
||g - ghat||^2``, and int_0^T ||e||^2 dt is the trapezoid rule on the record.

Statistics (``summary.json``): mean, sample standard deviation (ddof = 1), 5/50/95
percentiles, and the 95 % confidence interval of the mean by the normal approximation,
mean +- 1.96 std / sqrt(n), over the runs where the value is finite (``n`` is reported; a
diverged run has NaN samples after its divergence and NaN integrals). Memory stays flat in
the number of runs: chunks are streamed, percentile bands over time are computed one time
block at a time.
"""

from __future__ import annotations

import json
import math
import warnings
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import tomllib

from ..errors import UsageError
from ..io import atomic_write_bytes, atomic_write_text
from ..scenario.schema import Scenario, dump_scenario, scenario_from_dict, scenario_hash
from . import storage as st

__all__ = ["run_campaign", "compute_chunk", "summarize", "write_figures", "DEFAULT_CHUNK",
           "DEFAULT_RECORD_STEP"]

DEFAULT_CHUNK = 256
DEFAULT_RECORD_STEP = 0.01  # s
Z95 = 1.959963984540054

# ------------------------------------------------------------------------------ workers
_PROBLEMS: dict = {}


def _problem(toml_text: str, base_dir: str | None, h: str):
    pb = _PROBLEMS.get(h)
    if pb is None:
        from ..scenario.assemble import build_problem

        sc = scenario_from_dict(tomllib.loads(toml_text), "campaign scenario", base_dir)
        if scenario_hash(sc) != h:
            raise RuntimeError("campaign scenario changed in transit (hash mismatch)")
        _PROBLEMS.clear()
        pb = _PROBLEMS[h] = build_problem(sc)
    return pb


def _flat_batch(d: dict, names: tuple[str, ...], prefix: str = "") -> dict[str, np.ndarray]:
    """Arrays over runs of :func:`mjftc.metrics.batch_metrics`, keyed as
    :func:`storage.flatten_metrics` keys the per-run dictionary (lists 1-based, per-axis
    dictionaries by state name)."""
    out: dict[str, np.ndarray] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flat_batch(v, names, key + "."))
        elif v.ndim == 1:
            out[key] = v
        else:
            labels = names if k == "rms_per_axis" else [str(j + 1) for j in range(v.shape[1])]
            for j in range(v.shape[1]):
                out[f"{key}.{labels[j]}"] = v[:, j]
    return out


def chunk_arrays(res, metric_names) -> dict[str, np.ndarray]:
    """The stored arrays of the runs of one :class:`~mjftc.sim.result.SimResult`."""
    from ..metrics import batch_metrics

    R = res.n_runs
    pb = res.problem
    k = pb.second_order.k
    N = pb.system.n_modes
    norms: dict = {}
    flat = _flat_batch(batch_metrics(res, keep=norms), pb.system.state_names)
    met = np.full((len(metric_names), R), np.nan)
    for j, name in enumerate(metric_names):
        if name in flat:
            met[j] = flat[name]
    tim = np.empty((R, N))
    sw = np.empty(R, np.int64)
    for q in range(R):
        tim[q] = res.paths[q].occupation(N)
        sw[q] = res.paths[q].n_switches
    ex, eg = norms["state_error_norm"], norms["fault_error_norm"]
    e2 = ex**2 + eg**2
    ise = np.trapezoid(e2, res.t, axis=1) if res.t.size > 1 else np.zeros(R)
    out = {"metrics": np.ascontiguousarray(met.T)}
    out.update({
        "ise_e": ise, "diverged": res.diverged.astype(bool), "switches": sw,
        "time_in_mode": tim, "state_error_norm": ex, "fault_error_norm": eg,
        "attitude": np.ascontiguousarray(res.x[:, :, :k]),
        "mode_t": res.mode.astype(np.int8),
    })
    return out


def compute_chunk(toml_text, base_dir, h, seed, lo, hi, record_every, metric_names, c):
    """Simulate runs lo..hi-1 and return their stored arrays (runs in a worker)."""
    from ..sim.engine import simulate_problem

    pb = _problem(toml_text, base_dir, h)
    res = simulate_problem(pb, seed=seed, runs=np.arange(lo, hi), record_every=record_every)
    return chunk_arrays(res, metric_names)


# ------------------------------------------------------------------------------ layout
def _metric_names(pb) -> tuple[str, ...]:
    """Names of the flattened metrics, from the structure of run_metrics on a dummy result."""
    from ..metrics import run_metrics
    from ..model.markov import ModePath
    from ..sim.result import SimResult

    s = pb.system
    z = lambda d: np.zeros((1, 2, d))  # noqa: E731
    res = SimResult(problem=pb, seed=0, runs=np.zeros(1, int), t=np.array([0.0, pb.horizon]),
                    mode=np.zeros((1, 2), int), x=z(s.n), xhat=z(s.n), g=z(s.r), ghat=z(s.r),
                    u=z(s.m), diverged=np.zeros(1, bool), div_step=-np.ones(1, int),
                    div_state=-np.ones(1, int),
                    paths=[ModePath(np.zeros(1), np.zeros(1, np.int64), pb.horizon)])
    return tuple(st.flatten_metrics(run_metrics(res, 0)))


def _canonical(sc: Scenario) -> tuple[Scenario, str, str]:
    """The scenario as its TOML text re-read (what workers see), its text and hash."""
    text = dump_scenario(sc)
    sc2 = scenario_from_dict(tomllib.loads(text), f"scenario {sc.name!r}", sc.base_dir)
    return sc2, text, scenario_hash(sc2)


def _check_identity(out: Path, led: st.Ledger, h: str, seed: int, runs: int | None):
    if led.seed != seed:
        raise UsageError(f"--out {out}: the store was made with seed {led.seed}, not {seed}; "
                         f"resume with --seed {led.seed} or use another directory")
    if led.scenario_hash != h:
        raise UsageError(f"--out {out}: the store was made from another scenario (hash "
                         f"{led.scenario_hash[:12]}, this one {h[:12]}); resume with the same "
                         "scenario file or use another directory")
    if runs is not None and runs != led.layout.n_runs:
        raise UsageError(f"--out {out}: the store holds a campaign of {led.layout.n_runs} runs, "
                         f"not {runs}; resume with --runs {led.layout.n_runs}")


# ------------------------------------------------------------------------------ campaign
def run_campaign(
    scenario: Scenario | str,
    out: Path,
    *,
    runs: int,
    seed: int | None = None,
    chunk: int = DEFAULT_CHUNK,
    workers: int = 1,
    scheduler: str | None = None,
    resume: bool = False,
    record_step: float = DEFAULT_RECORD_STEP,
    progress: Callable[[int, int], None] | None = None,
    figures: bool = True,
) -> dict:
    """Run (or complete, with ``resume``) a Monte Carlo campaign into directory ``out``.

    Parameters
    ----------
    scenario : Scenario or str
        Loaded scenario, TOML path or packaged name.
    out : Path
        New (absent or empty) directory, or with ``resume`` the directory of an earlier
        campaign of the same scenario, seed and number of runs. On resume the stored chunk
        size and record step are used.
    runs : int
        Number of runs N (indices 0..N-1).
    seed : int, optional
        Overrides ``simulation.seed``; run i uses ``SeedSequence(seed, spawn_key=(i,))``.
    chunk, workers, scheduler
        Runs per chunk; local workers (1: a thread of this process; W > 1: W processes);
        or a Dask scheduler address (then ``workers`` is ignored).
    record_step : float
        Decimation of the stored record and of the metrics' grid, s (rounded to a multiple
        of the control period).
    progress : callable(done_runs, total_runs), optional

    Returns
    -------
    dict
        The summary (also written to ``out/summary.json``).

    Raises
    ------
    UsageError
        Bad arguments, an existing directory without ``resume``, a store of another
        scenario, seed or size, an unreachable or malformed scheduler.
    """
    from ..api import prepare

    for name, v in (("--runs", runs), ("--chunk", chunk), ("--workers", workers)):
        if not isinstance(v, (int, np.integer)) or v <= 0:
            raise UsageError(f"{name} {v}: must be a positive integer")
    if not (isinstance(record_step, (int, float)) and math.isfinite(record_step)
            and record_step > 0):
        raise UsageError(f"record_step {record_step}: must be > 0 (s)")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a directory; choose another path")
    if scheduler:
        from .executors import parse_scheduler_address

        parse_scheduler_address(scheduler)
    sc, pb = prepare(scenario, seed=seed)
    sc, text, h = _canonical(sc)
    seed = int(sc.simulation.seed)
    exists = out.exists() and any(out.iterdir())
    if exists and not resume:
        raise UsageError(f"--out {out}: exists and is not empty; pass --resume to complete "
                         "that campaign, or choose a new directory (nothing was overwritten)")
    led, ex = None, None
    if exists:
        led = st.open_ledger(out)
        _check_identity(out, led, h, seed, runs)
    if led is None or not led.complete:
        from .executors import make_executor

        # connect (or start the workers) before anything is written: an unreachable
        # scheduler leaves no directory behind
        ex = make_executor(workers, scheduler)
    if figures:
        import threading

        threading.Thread(target=_preload_plotting, name="mjftc-preload", daemon=True).start()
    # the cyclic garbage collector need not walk the tens of thousands of long-lived objects
    # of the imported libraries at every collection (2-3 % of a campaign's CPU, perf)
    import gc

    gc.freeze()
    try:
        summary = _run(out, exists, led, sc, pb, text, h, seed, runs, chunk,
                       record_step, ex, progress)
    except BaseException:
        if ex is not None:
            ex.close(cancel=True)
        raise
    finally:
        gc.unfreeze()  # a long-lived session (notebook) gets its collector back whole
    if ex is not None:
        ex.close()
    if figures:
        write_figures(out, summary)
    return summary


def _preload_plotting() -> None:
    """Import matplotlib while the chunks run (the kernel leaves the GIL free), so the
    figures at the end do not wait for it (about 0.3 s)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot  # noqa: F401
    except Exception:  # pragma: no cover - write_figures reports any real problem
        pass


def _run(out, exists, led, sc, pb, text, h, seed, runs, chunk, record_step, ex, progress):
    if exists:
        lay = led.layout
    else:
        rec_every = max(1, int(round(record_step / pb.Ts)))
        k = pb.second_order.k
        lay = st.CampaignLayout(
            n_runs=int(runs), chunk=int(chunk), n_time=pb.nsteps // rec_every + 1,
            record_step=rec_every * pb.Ts, axes=tuple(pb.system.state_names[:k]),
            n_modes=pb.system.n_modes, metric_names=_metric_names(pb))
        attrs = {
            "title": f"mjftc Monte Carlo campaign of scenario {sc.name!r}",
            "scenario_name": sc.name, "scenario_hash": h, "seed": seed,
            "scenario_toml": text, "horizon": pb.horizon, "horizon_units": "s",
            "record_step": lay.record_step, "record_step_units": "s",
            "record_every": rec_every, "control_rate": sc.simulation.control_rate,
            "n_runs": lay.n_runs, "chunk": lay.chunk,
            "error_definition": "e = [x - xhat; g - ghat] at the control samples",
            "metrics_grid": "metrics are computed from the decimated record (record_step)",
            "run_rng": "numpy SeedSequence(seed, spawn_key=(run,))",
            "ledger": "committed chunks are listed in ../ledger.json",
        }
        led = st.create_store(out, lay, attrs, h, seed)
    rec_every = max(1, int(round(lay.record_step / pb.Ts)))
    missing = led.missing
    total = lay.n_runs
    done = total - sum(lay.bounds(c)[1] - lay.bounds(c)[0] for c in missing)
    if progress:
        progress(done, total)
    if missing:
        grp = st.open_store(out)
        tasks = [(text, sc.base_dir, h, seed, *lay.bounds(c), rec_every, lay.metric_names, c)
                 for c in missing]
        for c, data in ex.imap_unordered(compute_chunk, tasks, key=lambda a: a[-1]):
            st.write_chunk(grp, lay, c, data)
            led.commit(c)
            lo, hi = lay.bounds(c)
            done += hi - lo
            if progress:
                progress(done, total)
    return summarize(out, problem=pb)


# ------------------------------------------------------------------------------ statistics
def describe(v: np.ndarray) -> dict:
    """mean, std, 5/50/95 percentiles and the normal-approximation 95 % CI of the mean."""
    v = np.asarray(v, float)
    f = v[np.isfinite(v)]
    n = int(f.size)
    if n == 0:
        return {"n": 0, "mean": None, "std": None, "p5": None, "p50": None, "p95": None,
                "ci95": None}
    mean = float(np.mean(f))
    std = float(np.std(f, ddof=1)) if n > 1 else 0.0
    half = Z95 * std / math.sqrt(n)
    p5, p50, p95 = (float(x) for x in np.percentile(f, [5, 50, 95]))
    return {"n": n, "mean": mean, "std": std, "p5": p5, "p50": p50, "p95": p95,
            "ci95": [mean - half, mean + half]}


def _percentile_bands(a: np.ndarray) -> np.ndarray:
    """(times, 3): the 5/50/95 % percentiles over runs (axis 0) of the finite values.

    One vectorised partition when there is no NaN (the usual case); numpy's per-column
    nanpercentile otherwise (a diverged run is NaN after its divergence). Both use linear
    interpolation, so they agree wherever both apply.
    """
    if np.isfinite(a).all():
        return np.percentile(a, [5, 50, 95], axis=0).T
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns
        return np.nanpercentile(a, [5, 50, 95], axis=0).T


def _p0(pb) -> np.ndarray:
    rz = pb.scenario.randomize
    gen = pb.system.generator
    if rz.initial_mode == "fixed":
        p = np.zeros(gen.n_modes)
        p[pb.initial_mode] = 1.0
        return p
    if rz.initial_mode == "stationary":
        return gen.stationary()
    p = np.asarray(rz.initial_mode, float)
    return p / p.sum()


def transient_occupancy(pb, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """P(r(t) = i) on ``t`` and the expected fraction of [0, T] spent in each mode.

    The fraction is (1/T) int_0^T p0^T expm(Pi s) ds, from one expm of the augmented matrix
    [[Pi, I], [0, 0]] (Van Loan).
    """
    import scipy.linalg

    Pi = pb.system.generator.Pi
    N = Pi.shape[0]
    p0 = _p0(pb)
    dt = t[1] - t[0] if t.size > 1 else 0.0
    E = scipy.linalg.expm(Pi * dt)
    pt = np.empty((t.size, N))
    p = p0.copy()
    for j in range(t.size):
        pt[j] = p
        p = p @ E
    T = pb.horizon
    Aug = np.zeros((2 * N, 2 * N))
    Aug[:N, :N] = Pi
    Aug[:N, N:] = np.eye(N)
    integral = p0 @ scipy.linalg.expm(Aug * T)[:N, N:]
    return pt, integral / T


def _is_linear(pb, t: np.ndarray) -> bool:
    """No known nonlinearity (f = 0) and a constant g on the record grid, nominal params."""
    if pb.per_run_signals:
        return False
    s = pb.signals
    f = s.evaluate("f", t, pb.param_values if len(pb.param_values) else None)
    g = s.evaluate("g", t, pb.param_values if len(pb.param_values) else None)
    return bool(np.all(f == 0.0) and np.all(g == g[:1]))


def exact_error_moment(pb, t: np.ndarray) -> np.ndarray:
    """E||e(t)||^2 of the continuous error dynamics e' = M_r e (g constant), via
    :func:`mjftc.design.certify.second_moments` (ImportError if it is not available)."""
    from ..design.certify import second_moments
    from ..estimation.adaptive import error_matrix

    sysm, g = pb.system, pb.gains
    Kg = np.einsum("ab,ibp->iap", g.Lambda, g.T)
    M = error_matrix(sysm.A, sysm.C, sysm.F, g.L, Kg, float(g.zeta))
    g0 = pb.signals.evaluate("g", [0.0], pb.param_values if len(pb.param_values) else None)[0]
    mu = np.concatenate([pb.x0 - pb.xhat0, g0 - pb.ghat0])
    S = np.outer(mu, mu)
    sp = pb.scenario.randomize.x0_spread
    if sp is not None:
        S[:sysm.n, :sysm.n] += np.diag(np.asarray(sp, float) ** 2 / 3.0)
    p0 = _p0(pb)
    X0 = p0[:, None, None] * S[None]
    X = second_moments(M, sysm.generator.Pi, X0, t)
    return np.trace(X, axis1=1, axis2=2)


def summarize(out: Path, problem=None) -> dict:
    """Reduce the committed store in run order; write ``out/summary.json``."""
    import zarr

    out = Path(out)
    led = st.open_ledger(out)
    lay = led.layout
    grp = zarr.open_group(str(out / st.STORE_NAME), mode="r", zarr_format=3)
    attrs = dict(grp.attrs)
    if problem is None:
        from ..scenario.assemble import build_problem

        problem = build_problem(scenario_from_dict(tomllib.loads(attrs["scenario_toml"]),
                                                   "campaign scenario"))
    pb = problem
    # only committed chunks count (a killed chunk may have left stale regions)
    sel = np.zeros(lay.n_runs, bool)
    for c in led.completed:
        lo, hi = lay.bounds(c)
        sel[lo:hi] = True
    n = int(sel.sum())
    T = lay.n_time
    t = np.arange(T) * lay.record_step
    summary: dict = {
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
    div = np.asarray(grp["diverged"][...])[sel]
    summary["diverged"] = {"count": int(div.sum()), "fraction": float(div.mean()) if n else None}
    mets = np.asarray(grp["metrics"][...])[sel]
    summary["metrics"] = {name: describe(mets[:, j]) for j, name in enumerate(lay.metric_names)}
    del mets
    summary["switches"] = describe(np.asarray(grp["switches"][...])[sel].astype(float))
    ise = np.asarray(grp["ise_e"][...])[sel]
    summary["ise_e"] = {**describe(ise), "units": "s",
                        "definition": "int_0^T ||e||^2 dt, trapezoid rule on the record"}

    # Everything over time in one pass over the record, one time chunk of the store (all
    # runs) in memory at a time: the store's time chunk is what fits in storage.BLOCK_MEMORY
    # (the whole record up to about 7000 runs). Sums run over the runs in run order, so
    # every bit of the result is independent of --chunk.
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
        a1, a2 = s1[t0:t1], s2[t0:t1]
        for j in range(ez.shape[0]):  # sequential in run order
            a1 += ez[j]
            a2 += ez[j] * ez[j]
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
        # numpy's partition releases the GIL: two series at a time on two threads (1.09 s
        # -> 0.61 s for four series of 10^4 runs x 1001 times, measured)
        names = ["error_norm"] + [f"attitude.{a}" for a in lay.axes]
        series = [en] + [att[:, :, j] for j in range(len(lay.axes))]
        with ThreadPoolExecutor(2) as pool:
            for name, b in zip(names, pool.map(_percentile_bands, series), strict=True):
                bands[name][t0:t1] = b
        del att, en, series
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = s1 / cnt
        var = (s2 - cnt * mean**2) / (cnt - 1)
        std = np.sqrt(np.maximum(var, 0.0))
        half = Z95 * std / np.sqrt(cnt)
        occ_frac = occ_t / nocc[:, None]
    summary["e2_t"] = {
        "t": t.tolist(), "mean": mean.tolist(), "std": std.tolist(),
        "ci95_low": (mean - half).tolist(), "ci95_high": (mean + half).tolist(),
        "n": cnt.astype(int).tolist(),
        "definition": "pointwise mean of ||e(t)||^2 over runs, normal-approximation 95 % CI",
    }
    summary["bands"] = {"percentiles": [5, 50, 95], "units": {"attitude": "rad"},
                        **{k_: v.tolist() for k_, v in bands.items()}}

    # mode occupancy vs the chain's distribution
    gen = pb.system.generator
    pt, frac_exp = transient_occupancy(pb, t)
    tim = np.asarray(grp["time_in_mode"][...])[sel] / pb.horizon
    mean_f = tim.mean(axis=0) if n else np.full(lay.n_modes, np.nan)
    sd_f = tim.std(axis=0, ddof=1) if n > 1 else np.zeros(lay.n_modes)
    se = sd_f / math.sqrt(max(n, 1))
    with np.errstate(invalid="ignore", divide="ignore"):
        z = (mean_f - frac_exp) / se
    summary["occupancy"] = {
        "modes": list(range(1, lay.n_modes + 1)),
        "time_fraction_mean": mean_f.tolist(), "time_fraction_se": se.tolist(),
        "time_fraction_ci95": [(mean_f - Z95 * se).tolist(), (mean_f + Z95 * se).tolist()],
        "expected_time_fraction": frac_exp.tolist(),
        "stationary": gen.stationary().tolist(),
        "z_score": [None if not math.isfinite(x) else float(x) for x in z],
        "definition": "fraction of [0, T] spent in each mode, mean over runs; expected = "
                      "(1/T) int_0^T p0^T expm(Pi s) ds (transient mean)",
        "fraction_at_t": occ_frac.tolist(), "expected_at_t": pt.tolist(),
    }

    # the exact second moment of the linear error dynamics, where it applies
    ex_cmp: dict = {"available": False}
    if not _is_linear(pb, t):
        ex_cmp["note"] = ("not a linear scenario (f != 0 or g not constant): no exact second "
                          "moment")
    else:
        try:
            exact = exact_error_moment(pb, t)
        except ImportError:
            ex_cmp["note"] = "mjftc.design.certify.second_moments is not available"
        else:
            d = mean - exact
            inside = (exact >= mean - half) & (exact <= mean + half)
            scale = max(float(np.max(np.abs(exact))), 1e-300)
            ex_cmp = {
                "available": True, "exact_mean": exact.tolist(), "difference": d.tolist(),
                "max_abs_difference": float(np.nanmax(np.abs(d))),
                "max_difference_over_max_exact": float(np.nanmax(np.abs(d)) / scale),
                "fraction_of_times_exact_inside_ci95": float(np.mean(inside)),
                "note": "continuous-time coupled moment equations of e' = M_r e; the campaign "
                        "runs the sampled-data observer (first-order accurate in Ts)",
            }
    summary["exact_second_moment"] = ex_cmp
    text = json.dumps(_jsonable(summary), indent=1) + "\n"
    atomic_write_text(out / "summary.json", text, durable=False)  # derived from the store
    return summary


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


# ------------------------------------------------------------------------------ figures
def write_figures(out: Path, summary: dict) -> list[Path]:
    """Percentile bands, the histogram of int ||e||^2 dt, mode occupancy (PNG, Agg)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import zarr

    out = Path(out)
    fig_dir = out / "figures"
    fig_dir.mkdir(exist_ok=True)
    t = np.asarray(summary["e2_t"]["t"])
    B = summary["bands"]
    n = summary["runs_completed"]
    paths = []

    def save(fig, name):  # derived from the store, like summary.json: atomic, no fsync
        import io

        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=110)
        plt.close(fig)
        atomic_write_bytes(fig_dir / name, buf.getvalue(), durable=False)
        paths.append(fig_dir / name)

    axes = [k[len("attitude."):] for k in B if k.startswith("attitude.")]
    # fixed margins rather than layout="constrained": its layout passes were 40 % of the
    # figures' time (cProfile), 0.45 s of a campaign (measured)
    hgt = 2.2 * len(axes) + 0.8
    fig, axs = plt.subplots(len(axes), 1, figsize=(7, hgt), sharex=True, squeeze=False)
    fig.subplots_adjust(left=0.12, right=0.97, top=1 - 0.5 / hgt, bottom=0.5 / hgt,
                        hspace=0.12)
    for ax, a in zip(axs[:, 0], axes, strict=True):
        b = np.asarray(B[f"attitude.{a}"], float)
        ax.fill_between(t, b[:, 0], b[:, 2], alpha=0.3, label="5-95 %")
        ax.plot(t, b[:, 1], lw=1.2, label="median")
        ax.set_ylabel(f"{a} [rad]")
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    axs[-1, 0].set_xlabel("time [s]")
    fig.suptitle(f"Attitude over {n} runs: 5-50-95 % percentile bands")
    save(fig, "attitude_bands.png")

    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    fig.subplots_adjust(left=0.13, right=0.97, top=0.89, bottom=0.08, hspace=0.22)
    b = np.asarray(B["error_norm"], float)
    ax1.fill_between(t, b[:, 0], b[:, 2], alpha=0.3, label="5-95 %")
    ax1.plot(t, b[:, 1], lw=1.2, label="median")
    ax1.set_yscale("symlog", linthresh=1e-3)
    ax1.set_ylabel("||e|| [state units]")
    ax1.set_title("estimation error ||[x - xhat; g - ghat]||")
    ax1.grid(alpha=0.3)
    ax1.legend(fontsize=8)
    e2 = summary["e2_t"]
    m = np.asarray(e2["mean"], float)
    ax2.fill_between(t, np.asarray(e2["ci95_low"], float), np.asarray(e2["ci95_high"], float),
                     alpha=0.3, label="95 % CI of the mean")
    ax2.plot(t, m, lw=1.2, label="Monte Carlo mean")
    exm = summary["exact_second_moment"]
    if exm.get("available"):
        ax2.plot(t, exm["exact_mean"], "k--", lw=1, label="exact (moment equations)")
    ax2.set_yscale("log")
    ax2.set_xlabel("time [s]")
    ax2.set_ylabel("E||e||^2 [state units^2]")
    ax2.set_title("mean square estimation error")
    ax2.grid(alpha=0.3)
    ax2.legend(fontsize=8)
    fig.suptitle(f"Estimation error over {n} runs")
    save(fig, "error_bands.png")

    grp = zarr.open_group(str(out / st.STORE_NAME), mode="r", zarr_format=3)
    led = st.open_ledger(out)
    vals = []
    for c in sorted(led.completed):
        lo, hi = led.layout.bounds(c)
        vals.append(np.asarray(grp["ise_e"][lo:hi]))
    v = np.concatenate(vals) if vals else np.zeros(0)
    v = v[np.isfinite(v)]
    fig, ax = plt.subplots(figsize=(7, 4))
    fig.subplots_adjust(left=0.1, right=0.97, top=0.91, bottom=0.13)
    if v.size:
        ax.hist(v, bins=min(60, max(10, int(np.sqrt(v.size)))), alpha=0.8, label=f"{v.size} runs")
        ie = summary["ise_e"]
        ax.axvline(ie["mean"], color="k", lw=1.2, label=f"mean {ie['mean']:.4g}")
        ax.axvspan(*ie["ci95"], color="k", alpha=0.15, label="95 % CI of the mean")
    ax.set_xlabel("int_0^T ||e||^2 dt [state units^2 s]")
    ax.set_ylabel("runs")
    ax.set_title("Integrated squared estimation error (stochastic stability, Def. 1)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    save(fig, "ise_histogram.png")

    oc = summary["occupancy"]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    fig.subplots_adjust(left=0.06, right=0.99, top=0.84, bottom=0.13, wspace=0.22)
    modes = np.asarray(oc["modes"])
    w = 0.27
    ax1.bar(modes - w, oc["time_fraction_mean"], w, label="Monte Carlo (mean)",
            yerr=Z95 * np.asarray(oc["time_fraction_se"], float), capsize=3)
    ax1.bar(modes, oc["expected_time_fraction"], w, label="transient mean (expm)")
    ax1.bar(modes + w, oc["stationary"], w, label="stationary")
    ax1.set_xticks(modes)
    ax1.set_xlabel("mode")
    ax1.set_ylabel("fraction of time [-]")
    ax1.set_title("Time in each mode")
    ax1.legend(fontsize=8)
    ax1.grid(alpha=0.3, axis="y")
    ft = np.asarray(oc["fraction_at_t"], float)
    pe = np.asarray(oc["expected_at_t"], float)
    for i, md in enumerate(modes):
        line, = ax2.plot(t, ft[:, i], lw=1, label=f"mode {md} (runs)")
        ax2.plot(t, pe[:, i], "--", color=line.get_color(), lw=1)
        ax2.axhline(oc["stationary"][i], color=line.get_color(), lw=0.6, ls=":")
    ax2.set_xlabel("time [s]")
    ax2.set_ylabel("P(r(t) = i) [-]")
    ax2.set_title("Mode distribution: runs (solid), p0 expm(Pi t) (dashed), stationary (dotted)",
                  fontsize=9)
    ax2.legend(fontsize=7, ncol=2)
    ax2.grid(alpha=0.3)
    fig.suptitle(f"Mode occupancy over {n} runs")
    save(fig, "mode_occupancy.png")
    return paths

