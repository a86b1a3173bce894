"""Monte Carlo campaigns: chunked, resumable, identical whatever the chunking or executor.

Run i of a campaign with seed s draws everything random (initial mode, x0 perturbation,
parameters, the exact CTMC mode path) from its own generator ``run_rng(s, i)``
(:mod:`mjftc.model.markov`), and the kernel computes each run independently of its batch, so
every stored number of run i is the same bit for bit for any chunk size, worker count or
executor. Chunks are committed to the store as they finish (:mod:`.storage`); the
reductions of ``summary.json`` take the runs in run order, never in completion order: a
new campaign's as its chunks come (:class:`.summary.Record`, a chunk that finishes early
waits for the ones before it), otherwise by reading the store back.

What a campaign computes, and on which grid
-------------------------------------------
The kernel records every ``record_every`` control samples (default: every 10 ms, i.e. 10 at
1 kHz), and *all* per-run metrics of a campaign (the metrics of ``mjftc simulate``,
:func:`mjftc.analysis.metrics.run_metrics`) are computed from that decimated record: settling times
have the record step as resolution, RMS values are over the decimated samples. Mode
occupancy and switch counts are exact (from the sampled path). The estimation error is
``e = [x - xhat; g - ghat]`` at the control samples, ``||e||^2 = ||x - xhat||^2 +
||g - ghat||^2``, and int_0^T ||e||^2 dt is the trapezoid rule on the record.

Statistics (``summary.json``, :mod:`.summary`): :mod:`mjftc.analysis.statistics`. The
figures of a campaign are drawn by :mod:`mjftc.report.campaign_figures`, which the
command that asks for them calls after :func:`run_campaign`.
"""

from __future__ import annotations

import contextvars
import math
from collections.abc import Callable
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import tomllib

from ..errors import StorageError, UsageError
from ..scenario.schema import Scenario, dump_scenario, scenario_from_dict, scenario_hash
from ..sim.budget import TIME_LIMIT
from . import storage as st
from .summary import Record, summarize

__all__ = ["run_campaign", "compute_chunk", "summarize", "store_maker", "DEFAULT_CHUNK",
           "DEFAULT_RECORD_STEP"]

DEFAULT_CHUNK = 256
DEFAULT_RECORD_STEP = 0.01  # s

# ------------------------------------------------------------------------------ workers
_PROBLEMS: dict = {}

_STORE_MAKER: contextvars.ContextVar = contextvars.ContextVar("mjftc_store_maker",
                                                              default=None)


@contextmanager
def store_maker(fn):
    """Within the block a new campaign's store is made by ``fn(out, lay, attrs, h, seed)``,
    which starts :func:`storage.create_store` elsewhere (another process: zarr's import
    and the metadata, Python that would hold this process's GIL while the chunk threads
    load the kernel) and returns a callable that waits for its Ledger, raising what
    create_store raised (or None: then this process makes it)."""
    token = _STORE_MAKER.set(fn)
    try:
        yield
    finally:
        _STORE_MAKER.reset(token)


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
    """Arrays over runs of :func:`mjftc.analysis.metrics.batch_metrics`, keyed as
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
    from ..analysis import metrics_kernel
    from ..analysis.metrics import batch_metrics

    R = res.n_runs
    pb = res.problem
    k = pb.second_order.k
    N = pb.system.n_modes
    norms: dict = {}
    # the kernel's record measured in one compiled pass (the same bits; 3.7x less CPU
    # than numpy's expressions, docs/PERFORMANCE.md), any other by numpy
    measure = (metrics_kernel.kernel_batch_metrics if metrics_kernel.applies(res)
               else batch_metrics)
    flat = _flat_batch(measure(res, keep=norms), pb.system.state_names)
    met = np.full((len(metric_names), R), np.nan)
    for j, name in enumerate(metric_names):
        if name in flat:
            met[j] = flat[name]
    tim, sw = _occupations(res.paths, N)
    ex, eg = norms["state_error_norm"], norms["fault_error_norm"]
    e2 = ex**2 + eg**2
    ise = np.trapezoid(e2, res.t, axis=1) if res.t.size > 1 else np.zeros(R)
    out = {"metrics": np.ascontiguousarray(met.T)}
    out.update({
        "ise_e": ise, "diverged": res.diverged.astype(bool), "switches": sw,
        "time_in_mode": tim, "state_error_norm": ex, "fault_error_norm": eg,
        # a view: the store's writer copies each time block into file order once
        "attitude": res.x[:, :, :k],
        "mode_t": res.mode.astype(np.int8),
        # what the computer was told ([mode_information]), the rotor vehicle's record and a
        # linear kind's flight run alike (SimResult.plant); the true mode where it is known
        "believed_t": (res.plant["believed"] if res.plant is not None else res.mode
                       ).astype(np.int8),
    })
    return out


def _occupations(paths, n_modes: int) -> tuple[np.ndarray, np.ndarray]:
    """(runs, modes) time in each mode and the switch counts of ``paths``: ModePath's
    occupation of every run in one bincount (each bin's durations added in the path's
    order from 0.0, as the run's own bincount adds them: the same bits; 2.8 ms -> 0.3 ms
    for 256 runs, measured)."""
    R = len(paths)
    lens = np.fromiter((len(p.times) for p in paths), np.int64, R)
    if R == 0:
        return np.empty((0, n_modes)), lens
    times = np.concatenate([np.asarray(p.times, float) for p in paths])
    modes = np.concatenate([np.asarray(p.modes, np.int64) for p in paths])
    last = np.cumsum(lens) - 1
    ends = np.empty_like(times)
    ends[:-1] = times[1:]
    ends[last] = [float(p.horizon) for p in paths]
    bins = np.repeat(np.arange(R, dtype=np.int64) * n_modes, lens) + modes
    tim = np.bincount(bins, weights=ends - times, minlength=R * n_modes)
    return tim.reshape(R, n_modes), lens - 1


def compute_chunk(toml_text, base_dir, h, seed, lo, hi, record_every, metric_names, spec, c):
    """Simulate runs lo..hi-1 and return their stored arrays (runs in a worker); ``spec``:
    on the specialised kernel (:func:`_specialized`)."""
    from ..sim.engine import simulate_problem

    pb = _problem(toml_text, base_dir, h)
    # the kernel always (never the reference loop, whatever is compiled when)
    res = simulate_problem(pb, seed=seed, runs=np.arange(lo, hi), record_every=record_every,
                           engine="kernel", specialize=bool(spec))
    return chunk_arrays(res, metric_names)


def _specialized(pb, scheduler) -> bool:
    """Whether this campaign's chunks run on the kernel specialised on the entry kinds
    (1.5x less CPU per step on the paper, docs/PERFORMANCE.md): when it is compiled on this
    machine (or MJFTC_KERNEL_SPECIALIZE=1 asks for it). Otherwise the general kernel runs
    the campaign and the specialised one compiles in the background once it has ended
    (:func:`_compile_specialized_later`), for the next campaign of these values, never on
    this one's critical path. Decided once, before any chunk, so a
    campaign never mixes the two (they agree bit for bit on every case of
    benchmarks/outputs_vs_commit.py; in principle only the sign of an exact zero can
    differ). A Dask cluster's workers have their own caches: the general kernel."""
    from ..sim.engine import specialize_mode, structure
    from ..sim.kernel.codegen import is_compiled

    mode = specialize_mode()
    if mode != "auto":
        return mode == "always"
    return not scheduler and is_compiled(structure(pb, specialize=True)[0])


def _compile_specialized_later(pb, scheduler) -> None:
    """After a campaign on the general kernel: compile the specialised one in the
    background for the next campaign of these values (not during this one: on two cores it
    would slow this campaign's chunks, or a general compile it waits for)."""
    from ..sim.engine import specialize_mode, structure

    if specialize_mode() != "auto" or scheduler:
        return
    from ..sim.kernel.background import compile_in_background

    compile_in_background(pb, structure(pb, specialize=True)[0])


# ------------------------------------------------------------------------------ layout
def _metric_names(pb) -> tuple[str, ...]:
    """Names of the flattened metrics, from the structure of run_metrics on a dummy result."""
    from ..analysis.metrics import run_metrics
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
        raise UsageError(f"out={out}: the store was made with seed {led.seed}, not {seed}; "
                         f"resume with seed={led.seed} or use another directory")
    if led.scenario_hash != h:
        raise UsageError(f"out={out}: the store was made from another scenario (hash "
                         f"{led.scenario_hash[:12]}, this one {h[:12]}); resume with the same "
                         "scenario file or use another directory")
    if runs is not None and runs != led.layout.n_runs:
        raise UsageError(f"out={out}: the store holds a campaign of {led.layout.n_runs} runs, "
                         f"not {runs}; resume with runs={led.layout.n_runs}")


#: the most runs of one campaign: run indices and their SeedSequence spawn keys are int64
MAX_RUNS = 2**62


def _check_args(out: Path, runs, chunk, workers, record_step, scheduler,
                force_workers: bool = False, seed=None) -> None:
    """UsageError for bad arguments, named as the caller of :func:`run_campaign` wrote them
    (``runs=0``; the CLI words them as its flags)."""
    for name, v in (("runs", runs), ("chunk", chunk), ("workers", workers)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v <= 0:
            raise UsageError(f"{name}={v}: must be a positive integer")
        if v > MAX_RUNS:
            raise UsageError(f"{name}={v}: more than {MAX_RUNS} (2^62); give a smaller number")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer))
                             or not 0 <= seed < 2**63):
        raise UsageError(f"seed={seed}: must be an integer in 0 .. 2^63 - 1")
    if not scheduler and not force_workers:
        from .executors import available_cores

        cores = available_cores()
        if workers > cores:
            raise UsageError(f"workers={workers}: more than the {cores} core(s) of this "
                             f"machine (more processes only add memory); give workers={cores} "
                             "or fewer, or force_workers=True to insist")
    if not (isinstance(record_step, (int, float)) and math.isfinite(record_step)
            and record_step > 0):
        raise UsageError(f"record_step={record_step}: must be > 0 (s)")
    if out.exists() and not out.is_dir():
        raise UsageError(f"out={out}: exists and is not a directory; choose another path")
    if scheduler:
        from .executors import parse_scheduler_address

        parse_scheduler_address(scheduler)


def _check_budget(out: Path, pb, runs, chunk, record_step, workers, scheduler, new) -> None:
    """Refuse (before the store exists) a campaign whose chunks in flight would not fit in
    memory, whose store would not fit on the disk, or that would run for days
    (:mod:`mjftc.sim.budget`)."""
    import shutil

    from ..sim.budget import check_budget, estimate
    from .executors import available_cores

    cores = available_cores()
    in_flight = (cores + 1) if workers == 1 else 2 * workers
    rec_every = max(1, int(round(record_step / pb.Ts)))
    est = estimate(pb, runs, rec_every, batch=chunk, in_flight=in_flight, store=new,
                   cores=cores)
    where = out if out.exists() else next((p for p in out.parents if p.exists()), None)
    free = shutil.disk_usage(where).free if new and where is not None else None
    check_budget(est, pb, runs, disk_free=free,
                 time_limit=None if scheduler else TIME_LIMIT)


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
    force_workers: bool = False,
    notify: Callable[[str], None] | None = None,
) -> dict:
    """Run (or complete, with ``resume``) a Monte Carlo campaign into directory ``out``.

    Writes the store and ``summary.json``; the figures are
    :func:`mjftc.report.campaign_figures.write_figures` (``mjftc montecarlo`` draws them).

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
        First called once the arguments and the store are checked and the executor is
        up, before any chunk runs.
    force_workers : bool
        Allow more local ``workers`` than cores (refused otherwise).
    notify : callable(str), optional
        Told what ``resume`` found: committed chunks whose files are missing or damaged,
        recomputed (one line each time).

    Returns
    -------
    dict
        The summary (also written to ``out/summary.json``).

    Raises
    ------
    UsageError
        Bad arguments, an existing directory without ``resume``, a store of another
        scenario, seed or size, an unreachable or malformed scheduler. The message names
        the parameter as ``name=value``.
    """
    from ..api import prepare
    from ..sim.engine import refuse_reference_only

    out = Path(out)
    _check_args(out, runs, chunk, workers, record_step, scheduler, force_workers, seed)
    sc, pb = prepare(scenario, seed=seed)
    refuse_reference_only(pb)  # before any file is written
    sc, text, h = _canonical(sc)
    seed = int(sc.simulation.seed)
    exists = out.exists() and any(out.iterdir())
    if exists and not resume:
        raise UsageError(f"out={out}: exists and is not empty; pass resume=True to complete "
                         "that campaign, or choose a new directory (nothing was overwritten)")
    led, ex = None, None
    if exists:
        led = st.open_ledger(out)
        _check_identity(out, led, h, seed, runs)
        damaged = st.verify(out, led)  # a store that cannot be trusted is refused here
    lay_runs, lay_chunk = (led.layout.n_runs, led.layout.chunk) if led else (runs, chunk)
    _check_budget(out, pb, lay_runs, lay_chunk, record_step, workers, scheduler, not exists)
    if exists and damaged:
        # the ledger must not vouch for data that is not there: recompute those chunks
        nr = sum(led.layout.bounds(c)[1] - led.layout.bounds(c)[0] for c in damaged)
        st.discard_chunks(out, led.layout, damaged)
        led.forget(damaged)
        if notify:
            notify(f"{len(damaged)} committed chunk(s) of {out} had missing or damaged files "
                   f"(chunk {', '.join(map(str, damaged[:5]))}"
                   f"{', ...' if len(damaged) > 5 else ''}): recomputing their {nr} runs")
    if led is None or not led.complete:
        from .executors import make_executor

        # connect (or start the workers) before anything is written: an unreachable
        # scheduler leaves no directory behind
        ex = make_executor(workers, scheduler)
    # the cyclic garbage collector need not walk the tens of thousands of long-lived objects
    # of the imported libraries at every collection (2-3 % of a campaign's CPU, perf), nor
    # run at all: the chunks make next to no cyclic garbage (a few objects of the ledger's
    # JSON per chunk; the rest is matplotlib's and pyparsing's, imported once), and it still
    # took 0.3 CPU-s of a 10^4-run campaign, mostly walking what the kernel's loading and
    # matplotlib's import made (measured with gc.callbacks)
    import gc

    collecting = gc.isenabled()
    gc.freeze()  # for any explicit collection (a library's gc.collect())
    gc.disable()
    try:
        spec = _specialized(pb, scheduler) if ex is not None else False
        summary = _run(out, exists, led, sc, pb, text, h, seed, runs, chunk,
                       record_step, ex, progress, spec)
    except BaseException:
        if ex is not None:
            ex.close(cancel=True)
        raise
    finally:
        gc.unfreeze()  # a long-lived session (notebook) gets its collector back whole
        if collecting:
            gc.enable()
    if ex is not None:
        ex.close()
        if not spec:
            _compile_specialized_later(pb, scheduler)
    return summary


def _run(out, exists, led, sc, pb, text, h, seed, runs, chunk, record_step, ex, progress,
         spec=False):
    record = None
    results = None

    def start(lay, chunks):
        # the chunks' results as they finish; the first chunks start now
        rec_every = max(1, int(round(lay.record_step / pb.Ts)))
        tasks = [(text, sc.base_dir, h, seed, *lay.bounds(c), rec_every, lay.metric_names,
                  spec, c) for c in chunks]
        return ex.imap_unordered(compute_chunk, tasks, key=lambda a: a[-1])

    if exists:
        lay = led.layout
    else:
        rec_every = max(1, int(round(record_step / pb.Ts)))
        k = pb.second_order.k
        lay = st.CampaignLayout(
            n_runs=int(runs), chunk=int(chunk), n_time=pb.nsteps // rec_every + 1,
            record_step=rec_every * pb.Ts, axes=tuple(pb.system.state_names[:k]),
            n_modes=pb.system.n_modes, metric_names=_metric_names(pb))
        # a new campaign's summary reduces the chunks as they come instead of reading the
        # record back (summary.Record); made first, so that its memory is touched while
        # the store is made and the chunk threads load the kernel (Python, on one core)
        if Record.fits(lay):
            record = Record(lay, told=not pb.idealised and lay.believed)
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
        # the chunks of a new campaign start before its store is made: the chunk threads
        # load the kernel while the store is made (zarr's import and metadata, 0.3-0.5 s
        # of Python, were on the critical path before the first chunk; measured), by
        # another process if store_maker says so, else by this thread
        make = _STORE_MAKER.get()
        made = make(out, lay, attrs, h, seed) if make is not None else None
        results = start(lay, range(lay.n_chunks))
        led = made() if made is not None else st.create_store(out, lay, attrs, h, seed)
    missing = led.missing
    total = lay.n_runs
    done = total - sum(lay.bounds(c)[1] - lay.bounds(c)[0] for c in missing)
    if progress:
        progress(done, total)
    if missing:
        grp = st.ChunkFiles(out, lay)  # chunk files as zarr writes them, without zarr
        if results is None:
            results = start(lay, missing)
        for c, data in results:
            try:
                st.write_chunk(grp, lay, c, data)
                led.commit(c, st.chunk_files(out, lay, c))
            except OSError as exc:
                raise _storage_error(out, led, exc) from None
            if record is not None:
                record.add(c, data)
            del data
            lo, hi = lay.bounds(c)
            done += hi - lo
            if progress:
                progress(done, total)
    try:
        return summarize(out, problem=pb, record=record)
    except OSError as exc:
        raise _storage_error(out, led, exc) from None


def _storage_error(out: Path, led, exc: OSError, kind: str = "campaign") -> StorageError:
    """Disk full (or another write failure) after the store exists: what is committed, and
    that ``resume`` finishes (an uncommitted chunk is recomputed whole). ``led``: a
    campaign's Ledger or a sweep's SweepLedger (``tally()``)."""
    done, chunks, runs, total = led.tally()
    return StorageError(f"out={out}: {exc.strerror or exc} while writing the {kind}; "
                        f"{done} of {chunks} chunks ({runs} of {total} runs) are committed "
                        "and kept; free space and run it again with resume=True to finish")
