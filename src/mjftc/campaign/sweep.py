"""Parameter sweeps on the campaign engine: every point a Monte Carlo campaign of N runs on
common random numbers, all points' chunks through one executor.

Run i of every point draws from the same generator ``run_rng(seed, i)`` (initial mode, x0,
parameters, the CTMC path), so where the swept key does not touch the generator every point
sees the same mode paths and differences between points are the key's, not noise; with
``markov.rate_scale`` each run keeps its jump chain and its holding times scale by 1/factor.

One process, one kernel: the kernel is compiled for a structure (dimensions, plant kind,
laws), never for values, and every swept key here is a value (``simulation.control_rate``
too: the period and the number of steps are kernel arguments), so all points run on the
same compiled kernel; the chunks of all points go to one executor (threads of this
process, W processes or a Dask cluster, as :func:`mjftc.campaign.runner.run_campaign`),
in point order, so a sweep pays the start-up, the kernel-cache load and the worker pool
once. A point's chunk computes exactly what :func:`~mjftc.campaign.runner.compute_chunk`
computes for a campaign of that point's scenario, and its statistics are the campaign
summary (:func:`mjftc.campaign.summary.summary_of`) of its committed chunks: bit for bit
those of ``mjftc montecarlo`` on the scenario edited by hand.

A point whose problem cannot be built (an infeasible design at some zeta) or whose chunk
raises is recorded as failed with its reason (ledger, ``point_status``, summary) and the
sweep goes on; a point with diverged runs is summarised with its diverged count.
Bad keys and values are refused before anything is written.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import numpy as np
import tomllib

from ..errors import MjftcError, UsageError
from . import storage as st
from . import sweep_store as ss
from .runner import (
    DEFAULT_CHUNK,
    DEFAULT_RECORD_STEP,
    _canonical,
    _check_args,
    _metric_names,
    _storage_error,
)
from .sweep_grid import RATE_SCALE, Axis, grid, key_unit, parse_key, parse_set, point_scenario

__all__ = ["run_sweep", "plan_sweep", "SweepPlan", "compute_point_chunk", "STEP_RATE",
           "LIMIT_SECONDS", "LIMIT_BYTES"]

#: control steps per second and core of the compiled kernel on the paper scenario, for the
#: estimate printed before a sweep (docs/PERFORMANCE.md: 1.29e7 steps/s on 2 cores)
STEP_RATE = 6.0e6
#: a sweep estimated above either limit is refused unless ``yes`` (``--yes``)
LIMIT_SECONDS = 30 * 60.0
LIMIT_BYTES = 8 * 2**30


@dataclass
class Point:
    index: int
    values: tuple[float, ...]
    scenario: object = None
    text: str = ""
    hash: str = ""
    problem: object = None
    failed: str | None = None  # why the problem could not be built


@dataclass
class SweepPlan:
    """What a sweep will run, computed (and validated) before anything is written."""

    axes: list[Axis]
    zip: bool
    shape: tuple[int, ...]
    points: list[Point]
    base: object  # the base scenario (seed applied)
    base_hash: str
    seed: int
    runs: int
    layout: st.CampaignLayout  # of one point (chunk = the new store's)
    rec_every: dict[int, int]  # per point
    steps: int  # control steps of one run (the longest point)

    @property
    def dims(self) -> tuple[str, ...]:
        return ("point",) if self.zip else tuple(a.key for a in self.axes)

    @property
    def ok(self) -> list[Point]:
        return [p for p in self.points if p.failed is None]

    def identity(self) -> dict:
        return {"base_hash": self.base_hash, "seed": self.seed, "runs": self.runs,
                "zip": self.zip, "keys": [a.key for a in self.axes],
                "values": [list(a.values) for a in self.axes],
                "point_hashes": [p.hash for p in self.points]}

    def size(self) -> tuple[int, float, float]:
        """(control steps, estimated seconds on this machine's cores, store bytes)."""
        from .executors import available_cores

        total = len(self.points) * self.runs * self.steps
        secs = total / (STEP_RATE * available_cores())
        lay = self.layout
        per_run = lay.n_time * (len(lay.axes) + 2) * 8 + lay.n_time + 8 * len(lay.metric_names)
        return total, secs, 0.7 * per_run * self.runs * len(self.points)  # LZ4: ~67 %

    def describe(self) -> str:
        total, secs, nbytes = self.size()
        shape = " x ".join(str(n) for n in self.shape)
        return (f"sweep: {len(self.points)} points ({shape}{', zipped' if self.zip else ''})"
                f" x {self.runs} runs x {self.steps} steps = {total:.3g} steps; "
                f"estimate {_duration(secs)}, store about {nbytes / 2**20:,.3g} MiB")


def _duration(s: float) -> str:
    if s < 120:
        return f"{s:.2g} s" if s < 10 else f"{s:.0f} s"
    return f"{s / 60:.0f} min" if s < 7200 else f"{s / 3600:.1f} h"


def _point_label(axes: list[Axis], values) -> str:
    return ", ".join(f"{a.key}={v:g}" for a, v in zip(axes, values, strict=True))


def _common_record_step(record_step: float, rates: list[float]) -> float:
    """The smallest multiple of every point's control period that is >= ``record_step``
    (within 1e-9): one time axis for all points. ``record_step`` itself where the rates
    allow (1 kHz and 500 Hz for 0.01 s); 0.012 s for 1 kHz and 250 Hz."""
    fr = [Fraction(r).limit_denominator(10**6) for r in rates]
    num = math.gcd(*(f.numerator for f in fr))
    den = math.lcm(*(f.denominator for f in fr))
    g = Fraction(num, den)  # the largest rate of which every rate is a multiple
    m = max(1, math.ceil(record_step * g - 1e-9))
    return float(m / g)


def plan_sweep(scenario, sets: list[str], *, runs: int, seed: int | None = None,
               zip_: bool = False, chunk: int = DEFAULT_CHUNK,
               record_step: float = DEFAULT_RECORD_STEP) -> SweepPlan:
    """The sweep's points with their scenarios and problems; UsageError / ScenarioError for a
    bad key or value (naming ``set`` and the point)."""
    from ..scenario.assemble import build_problem
    from ..scenario.schema import resolve_scenario, scenario_dict, scenario_from_dict
    from ..sim.engine import refuse_reference_only

    # the base scenario need not build (its zeta may be one the design cannot meet): only
    # the points are built
    sc0 = resolve_scenario(scenario) if isinstance(scenario, (str, Path)) else scenario
    doc = scenario_dict(sc0)
    if seed is not None:
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise UsageError(f"seed={seed}: must be an integer >= 0")
        doc["simulation"]["seed"] = int(seed)
    base, _, base_hash = _canonical(scenario_from_dict(doc, "option", sc0.base_dir))
    doc = scenario_dict(base)
    if isinstance(sets, str):
        sets = [sets]
    axes = [parse_set(s, doc) for s in sets]
    shape, values = grid(axes, zip_)
    points = []
    for i, vals in enumerate(values):
        label = _point_label(axes, vals)
        sc = point_scenario(doc, axes, vals, base.base_dir, f"set={label!r}")
        sc, text, h = _canonical(sc)
        pt = Point(i, vals, sc, text, h)
        try:
            pt.problem = build_problem(sc)
        except MjftcError as exc:
            # the schema took the value but the problem cannot be built there (an infeasible
            # design at this zeta, gains that cannot be placed): recorded, the sweep goes on
            pt.failed = f"{type(exc).__name__}: {exc}"
        except np.linalg.LinAlgError as exc:
            pt.failed = f"LinAlgError: {exc}"
        points.append(pt)
    ok = [p for p in points if p.failed is None]
    rec_every, steps, lay = {}, 0, None
    if ok:
        refuse_reference_only(ok[0].problem)  # a plant kind the kernel cannot run
        rs = _common_record_step(record_step, [1.0 / p.problem.Ts for p in ok])
        for p in ok:
            pb = p.problem
            re_ = max(1, int(round(rs / pb.Ts)))
            k = pb.second_order.k
            lp = st.CampaignLayout(
                n_runs=int(runs), chunk=int(chunk), n_time=pb.nsteps // re_ + 1,
                record_step=re_ * pb.Ts, axes=tuple(pb.system.state_names[:k]),
                n_modes=pb.system.n_modes, metric_names=_metric_names(pb))
            if lay is None:
                lay = lp
            elif (lp.n_time, lp.axes, lp.n_modes, lp.metric_names) != (
                    lay.n_time, lay.axes, lay.n_modes, lay.metric_names):
                raise UsageError(f"set={_point_label(axes, p.values)!r}: this point's record "
                                 "has another shape (times, axes, modes or metrics) than the "
                                 "first point's; a sweep's points share one store: sweep "
                                 "values that keep the system's dimensions and time axis")
            rec_every[p.index] = re_
            steps = max(steps, pb.nsteps * max(1, int(pb.scenario.simulation.substeps)))
    else:
        raise UsageError(f"set={_point_label(axes, points[0].values)!r}: no point of the "
                         f"sweep can be built (the first: {points[0].failed}); give values "
                         "where the scenario is valid (nothing was written)")
    return SweepPlan(axes, bool(zip_), shape, points, base, base_hash,
                     int(base.simulation.seed), int(runs), lay, rec_every, steps)


# ------------------------------------------------------------------------------ workers
_CACHE: dict = {}  # scenario hash -> Problem
_CACHE_SIZE = 4
_LOCK = threading.Lock()


def _point_problem(text: str, base_dir, h: str):
    """The problem of a point's canonical TOML (built once per process; the sweeping
    process hands its own in, :func:`_pin`)."""
    pb = _CACHE.get(h)
    if pb is not None:
        return pb
    with _LOCK:
        pb = _CACHE.get(h)
        if pb is None:
            from ..scenario.assemble import build_problem
            from ..scenario.schema import scenario_from_dict, scenario_hash

            sc = scenario_from_dict(tomllib.loads(text), "sweep point scenario", base_dir)
            if scenario_hash(sc) != h:
                raise RuntimeError("sweep point scenario changed in transit (hash mismatch)")
            while len(_CACHE) >= _CACHE_SIZE and not _PINNED:
                _CACHE.pop(next(iter(_CACHE)))
            pb = _CACHE[h] = build_problem(sc)
    return pb


_PINNED: list = []


def compute_point_chunk(text, base_dir, h, seed, lo, hi, record_every, metric_names, spec,
                        key):
    """Runs lo..hi-1 of one point: :func:`~mjftc.campaign.runner.compute_chunk`'s arrays, or
    the reason (a string) if the point cannot be simulated."""
    from ..sim.engine import simulate_problem
    from .runner import chunk_arrays

    try:
        pb = _point_problem(text, base_dir, h)
        res = simulate_problem(pb, seed=seed, runs=np.arange(lo, hi), record_every=record_every,
                               engine="kernel", specialize=bool(spec))
        return chunk_arrays(res, metric_names)
    except MjftcError as exc:
        return f"{type(exc).__name__}: {exc}"


def _specialized(plan: SweepPlan, scheduler) -> bool:
    """As :func:`mjftc.campaign.runner._specialized`, for every point at once: the
    specialised kernel when every point's is compiled (a swept value can turn an entry zero
    or equal in every mode: another specialised structure), else the general kernel, which
    serves them all."""
    from ..sim.engine import specialize_mode, structure
    from ..sim.kernel.codegen import is_compiled

    mode = specialize_mode()
    if mode != "auto":
        return mode == "always"
    if scheduler:
        return False
    seen = set()
    for p in plan.ok:
        s = structure(p.problem, specialize=True)[0]
        if s not in seen and not is_compiled(s):
            return False
        seen.add(s)
    return True


# ------------------------------------------------------------------------------ the sweep
def _attrs(plan: SweepPlan, text: str) -> dict:
    sc = plan.base
    return {
        "title": f"mjftc parameter sweep of scenario {sc.name!r}",
        "kind": "sweep", "scenario_name": sc.name, "scenario_hash": plan.base_hash,
        "seed": plan.seed, "scenario_toml": text,
        "keys": [a.key for a in plan.axes], "zip": plan.zip, "shape": list(plan.shape),
        "dims": list(plan.dims),
        "point_values": [list(p.values) for p in plan.points],
        "point_hashes": [p.hash for p in plan.points],
        "point_scenarios": [p.text for p in plan.points],
        "horizon": plan.ok[0].problem.horizon, "horizon_units": "s",
        "record_step": plan.layout.record_step, "record_step_units": "s",
        "n_runs": plan.runs, "chunk": plan.layout.chunk,
        "common_random_numbers": "run i of every point draws from SeedSequence(seed, "
                                 "spawn_key=(i,))",
        "error_definition": "e = [x - xhat; g - ghat] at the control samples",
        "metrics_grid": "metrics are computed from the decimated record (record_step)",
        "ledger": "committed (point, chunk) pairs and failed points are in ../ledger.json",
    }


def _coords(plan: SweepPlan) -> dict:
    if plan.zip:
        return {a.key: (("point",), list(a.values)) for a in plan.axes}
    return {a.key: ((a.key,), list(a.values)) for a in plan.axes}


def _check_identity(out: Path, led: ss.SweepLedger, plan: SweepPlan) -> None:
    mine = plan.identity()
    for k, what in (("base_hash", "scenario"), ("seed", "seed"), ("runs", "runs"),
                    ("keys", "set"), ("values", "set"), ("zip", "zip"),
                    ("point_hashes", "set")):
        if led.identity.get(k) != mine[k]:
            was = led.identity.get(k)
            shown = f" (the store's: {was})" if k in ("seed", "runs", "keys", "zip") else ""
            raise UsageError(f"out={out}: the store was made with another {what}{shown}; "
                             "resume with the same scenario, --set, --runs and --seed as the "
                             "sweep that made it, or use another directory")


def run_sweep(
    scenario,
    out: Path,
    *,
    sets: list[str],
    runs: int,
    seed: int | None = None,
    zip_: bool = False,
    chunk: int = DEFAULT_CHUNK,
    workers: int = 1,
    scheduler: str | None = None,
    resume: bool = False,
    yes: bool = False,
    record_step: float = DEFAULT_RECORD_STEP,
    figure_metrics: tuple[str, ...] = (),
    on_plan: Callable[[SweepPlan], None] | None = None,
    progress: Callable[[int, int], None] | None = None,
    force_workers: bool = False,
    notify: Callable[[str], None] | None = None,
) -> dict:
    """Run (or complete, with ``resume``) a parameter sweep into directory ``out``.

    Writes ``out/sweep.zarr``, ``out/ledger.json``, ``out/points/NNNN.json`` (every point's
    campaign summary, as ``mjftc montecarlo`` writes it) and ``out/summary.json`` (every
    point's values, status and statistics with 95 % CIs); the figures are
    :func:`mjftc.report.sweep_figures.write_sweep_figures`.

    Parameters
    ----------
    scenario : Scenario or str
        The base scenario (loaded, a TOML path or a packaged name).
    out : Path
        New (absent or empty) directory, or with ``resume`` the directory of an earlier sweep
        of the same scenario, sets, runs and seed.
    sets : list of str
        ``KEY=VALUES`` (:mod:`.sweep_grid`).
    runs : int
        Runs per point N (indices 0..N-1, the same at every point).
    seed, chunk, workers, scheduler, record_step
        As :func:`mjftc.campaign.runner.run_campaign`.
    zip_ : bool
        The i-th values of all keys together instead of the Cartesian product.
    yes : bool
        Run a sweep estimated above LIMIT_SECONDS or LIMIT_BYTES.
    figure_metrics : tuple of str
        Recorded in the summary (``figure_metrics``): the metrics its figure shows.
    on_plan : callable(SweepPlan), optional
        Called once the points are built and checked, before anything is written (the CLI
        prints ``plan.describe()``, the size and time estimate, and checks its metric
        names); an exception it raises leaves nothing behind.
    progress : callable(done_runs, total_runs), optional
        As for run_campaign (runs over all points).
    force_workers : bool
        Allow more local ``workers`` than cores (refused otherwise), as run_campaign.
    notify : callable(str), optional
        Told what ``resume`` found: committed (point, chunk) pairs whose files are missing
        or damaged, recomputed (one line).

    Returns
    -------
    dict
        The sweep summary (also ``out/summary.json``).
    """
    from .executors import make_executor

    out = Path(out)
    _check_args(out, runs, chunk, workers, record_step, scheduler, force_workers)
    exists = out.exists() and any(out.iterdir())
    if exists and not resume:
        raise UsageError(f"out={out}: exists and is not empty; pass resume=True to complete "
                         "that sweep, or choose a new directory (nothing was overwritten)")
    led = ss.open_sweep_ledger(out) if exists else None
    plan = plan_sweep(scenario, sets, runs=runs, seed=seed, zip_=zip_,
                      chunk=led.layout.chunk if led else chunk, record_step=record_step)
    damaged = []
    if led is not None:
        _check_identity(out, led, plan)
        plan.layout = led.layout
        damaged = ss.verify(out, led)  # a store that cannot be trusted is refused here
    total, secs, nbytes = plan.size()
    if not yes and (secs > LIMIT_SECONDS or nbytes > LIMIT_BYTES):
        raise UsageError(f"{plan.describe()}: above the limits ({_duration(LIMIT_SECONDS)}, "
                         f"{LIMIT_BYTES / 2**30:.0f} GiB of store); pass yes=True to run it, "
                         "or give fewer points or runs (nothing was written)")
    if on_plan:
        on_plan(plan)
    if damaged:
        # the ledger must not vouch for data that is not there: recompute those pairs
        lay = led.layout
        nr = sum(lay.bounds(c)[1] - lay.bounds(c)[0] for _, c in damaged)
        ss.discard(out, led, damaged)
        led.forget(damaged)
        if notify:
            shown = ", ".join(f"point {p} chunk {c}" for p, c in damaged[:5])
            notify(f"{len(damaged)} committed chunk(s) of {out} had missing or damaged files "
                   f"({shown}{', ...' if len(damaged) > 5 else ''}): recomputing their "
                   f"{nr} runs")
    ex = None
    if led is None or not led.complete:
        ex = make_executor(workers, scheduler)
    import gc

    gc.freeze()
    _CACHE.clear()
    for p in plan.ok:  # in this process the workers use the problems built here
        _CACHE[p.hash] = p.problem
    _PINNED.append(True)
    spec = False
    try:
        spec = _specialized(plan, scheduler) if ex is not None else False
        summary = _run(out, led, plan, ex, spec, progress, tuple(figure_metrics))
    except BaseException:
        if ex is not None:
            ex.close(cancel=True)
        raise
    finally:
        _PINNED.clear()
        _CACHE.clear()
        gc.unfreeze()
    if ex is not None:
        ex.close()
        if not spec:
            from .runner import _compile_specialized_later

            _compile_specialized_later(plan.ok[0].problem, scheduler)
    return summary


def _run(out: Path, led, plan: SweepPlan, ex, spec: bool, progress, fm=()) -> dict:
    lay = plan.layout
    if led is None:
        led = ss.SweepLedger(out / ss.LEDGER_NAME, plan.identity(), lay, plan.shape)
        led = ss.create_sweep_store(out, led, plan.dims, _coords(plan),
                                    _attrs(plan, _base_text(plan)))
    for p in plan.points:
        if p.failed is not None and p.index not in led.failed:
            led.fail(p.index, p.failed)
    runs_of = lambda c: lay.bounds(c)[1] - lay.bounds(c)[0]  # noqa: E731
    total = lay.n_runs * len(plan.points)
    done = sum(runs_of(c) for p, c in led.completed) + lay.n_runs * len(led.failed)
    if progress:
        progress(done, total)
    grp = ss.open_sweep_store(out)
    tasks = [(p.text, p.scenario.base_dir, p.hash, plan.seed, *lay.bounds(c),
              plan.rec_every[p.index], lay.metric_names, spec, (p.index, c))
             for p in plan.ok if p.index not in led.failed for c in led.missing(p.index)]
    if tasks:
        for (i, c), data in ex.imap_unordered(compute_point_chunk, tasks, key=lambda a: a[-1]):
            if i in led.failed:
                continue
            try:
                if isinstance(data, str):
                    done += lay.n_runs - sum(runs_of(q) for q in range(lay.n_chunks)
                                             if (i, q) in led.completed)
                    led.fail(i, data)
                else:
                    ss.write_point_chunk(grp, led, i, c, data)
                    led.commit(i, c, ss.point_chunk_files(out, led, i, c))
                    done += runs_of(c)
            except OSError as exc:  # disk full: one line, what is kept, --resume finishes
                raise _storage_error(out, led, exc, "sweep") from None
            if progress:
                progress(done, total)
    try:
        return summarize_sweep(out, plan, led, grp, fm)
    except OSError as exc:
        raise _storage_error(out, led, exc, "sweep") from None


def _base_text(plan: SweepPlan) -> str:
    from ..scenario.schema import dump_scenario

    return dump_scenario(plan.base)


# ------------------------------------------------------------------------------ summary
_POINT_STATS = ("diverged", "metrics", "switches", "ise_e")


def plan_from_store(out: Path, led: ss.SweepLedger, attrs: dict) -> SweepPlan:
    """The plan of the sweep in ``out`` from its store's attributes (what ``mjftc report``
    summarises a sweep from); the points' problems built again (failed ones not)."""
    from ..scenario.assemble import build_problem
    from ..scenario.schema import scenario_from_dict

    keys = list(attrs["keys"])
    pvals = [tuple(v) for v in attrs["point_values"]]
    zip_ = bool(attrs["zip"])
    if zip_:
        axes = [Axis(k, (), tuple(v[j] for v in pvals)) for j, k in enumerate(keys)]
    else:
        axes = [Axis(k, (), tuple(dict.fromkeys(v[j] for v in pvals)))
                for j, k in enumerate(keys)]
    base = scenario_from_dict(tomllib.loads(attrs["scenario_toml"]), "sweep scenario")
    points = []
    for i, (vals, text, h) in enumerate(zip(pvals, attrs["point_scenarios"],
                                            attrs["point_hashes"], strict=True)):
        sc = scenario_from_dict(tomllib.loads(text), "sweep point scenario")
        pt = Point(i, vals, sc, text, h)
        if i in led.failed:
            pt.failed = led.failed[i]
        else:
            try:
                pt.problem = build_problem(sc)
            except MjftcError as exc:  # not recorded yet (the sweep was killed before)
                pt.failed = f"{type(exc).__name__}: {exc}"
        points.append(pt)
    return SweepPlan(axes, zip_, tuple(led.shape), points, base, attrs["scenario_hash"],
                     int(attrs["seed"]), int(attrs["n_runs"]), led.layout, {}, 0)


def summarize_sweep(out: Path, plan: SweepPlan, led: ss.SweepLedger, grp, figure_metrics=(),
                    write: bool = True) -> dict:
    """Each point's campaign summary (``points/NNNN.json``), the point statuses in the store,
    and the sweep's ``summary.json``; with ``write=False`` only the summary, written nowhere
    (``mjftc report`` of an unfinished sweep)."""
    import json

    from .. import provenance
    from ..io import atomic_write_text
    from .summary import _jsonable, summary_of

    attrs = dict(grp.attrs)
    width = max(4, len(str(len(plan.points) - 1)))
    status = np.empty(plan.shape, dtype=object)
    rows = []
    for p in plan.points:
        gi = np.unravel_index(p.index, plan.shape)
        row = {"index": p.index, "grid_index": [int(i) for i in gi],
               "values": {a.key: v for a, v in zip(plan.axes, p.values, strict=True)},
               "scenario_hash": p.hash}
        reason = led.failed.get(p.index)
        if reason is not None:
            row.update(status="failed", reason=reason, runs_completed=0)
            status[gi] = f"failed: {reason}"
            rows.append(row)
            continue
        pl = led.point_ledger(p.index)
        if not pl.completed:
            row.update(status="pending", runs_completed=0)
            status[gi] = "pending"
            rows.append(row)
            continue
        s = summary_of(ss.PointGroup(grp, led, p.index),
                       {**attrs, "scenario_name": p.scenario.name}, pl, p.problem)
        if write:
            atomic_write_text(out / "points" / f"{p.index:0{width}d}.json",
                              json.dumps(_jsonable(s), indent=1) + "\n", durable=False)
        nd = s["diverged"]["count"]
        st_ = ("partial" if not s["complete"] else
               f"diverged: {nd} of {s['runs_completed']} runs" if nd else "ok")
        row.update(status="ok" if st_ == "ok" else st_.split(":")[0], runs_completed=
                   s["runs_completed"], summary_file=f"points/{p.index:0{width}d}.json")
        if nd:
            row["reason"] = f"{nd} of {s['runs_completed']} runs diverged"
        row.update({k: s[k] for k in _POINT_STATS})
        oc = s["occupancy"]
        row["occupancy"] = {k: oc[k] for k in ("modes", "time_fraction_mean",
                                               "time_fraction_ci95", "expected_time_fraction")}
        status[gi] = st_
        rows.append(row)
    if write:
        grp["point_status"][...] = status
    summary = {
        "kind": "sweep", "mjftc_version": provenance.version(),
        "command": provenance.command() or attrs.get("command"),
        "scenario": plan.base.name, "scenario_hash": plan.base_hash, "seed": plan.seed,
        "keys": [a.key for a in plan.axes], "zip": plan.zip, "shape": list(plan.shape),
        "units": {a.key: key_unit(a if a.path or a.key == RATE_SCALE else
                                  Axis(a.key, parse_key(a.key), a.values), plan.base)
                  for a in plan.axes},
        "dims": list(plan.dims), "runs": plan.runs, "record_step": plan.layout.record_step,
        "complete": led.complete, "n_points": len(plan.points),
        "n_failed": sum(r["status"] == "failed" for r in rows),
        "figure_metrics": list(figure_metrics),
        "statistics": "per point: mean, std (ddof=1), 5/50/95 percentiles over its runs with "
                      "a finite value (n); ci95 = mean +- 1.96 std/sqrt(n); every point on the "
                      "same random numbers (run i: SeedSequence(seed, spawn_key=(i,)))",
        "points": rows,
    }
    if write:
        atomic_write_text(out / "summary.json",
                          json.dumps(_jsonable(summary), indent=1) + "\n", durable=False)
    return _jsonable(summary)
