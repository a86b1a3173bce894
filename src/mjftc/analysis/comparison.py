"""Comparisons of observers and controllers on one identical mode path (Section 4, Figs. 5-10).

Every variant (observer law x controller law) of one comparison runs on the *same* mode path,
the same signals and the same initial state: the path is drawn once with
``problem.draw_run(seed, 0)`` and forced on every simulation (``paths=[path]``).

The baselines' gains come from :mod:`mjftc.analysis.tuning`; the files and figures of a
comparison are written by :mod:`mjftc.report.comparison`.

Metrics (columns of ``comparison.csv``)
---------------------------------------
``variant``, ``observer``, ``controller``, ``tuning`` (the gains set by the rule, or
"scenario"), ``diverged``;
``resp_<t>s``: estimation response time after the fault onset at t (s): the time after the
onset for |g_c - ghat_c| to enter and stay within 10 % of the amplitude of the channel, the
amplitude being max |g_c| over the segment up to the next onset; the stay is required up to
the next onset only (:func:`segment_response_time`;
``mjftc.analysis.metrics.response_time`` requires it to the end of the record, which a later
onset breaks). The column is the worst channel
among those that jump at t; ``resp_<t>s_g<c>`` per channel. Onsets are the discontinuities of
g (:func:`fault_onsets`); empty when the segment never settles;
``switch_est_peak``: max |g_c - ghat_c| within 0.1 s after any mode switch (N m): the
sampled-data transient of a switch (the mode changes between samples);
``ss_est_rms``: RMS of ||g - ghat|| over the last 70 % of the horizon (N m), ``ss_est_rel``
the same divided by RMS ||g||;
``settle_<state>`` (s, ``mjftc.analysis.metrics.settling_time`` with the settle band, empty = never)
and ``overshoot_<state>`` (fraction of |x1(0) - x_d|) per attitude axis;
``settle_max``: the worst axis; ``z1_late_max``: max over axes and t >= 0.3 T of |z1_a| (rad);
``iae``, ``ise``: integrals of ||z1|| and ||z1||^2 over the horizon;
``energy``: int ||u||^2 dt (N^2 m^2 s); ``u_peak``: max |u_j| (N m);
``chattering``: total variation of u (summed over inputs) per second (N m / s);
``chattering_net``: the same for u + f, which removes the known nonlinearity's compensation
(-f = -5 sin(pi t) in the paper) that dominates the first;
``hf_share``: the share of the energy of u - mean(u) above 50 Hz
(:mod:`mjftc.analysis.chattering`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..errors import UsageError
from ..scenario.schema import Scenario
from .chattering import hf_share
from .metrics import iae, ise, overshoot, rms, settling_time, total_variation
from .tuning import _apply_tuning, tune_baselines

__all__ = ["OBSERVERS", "CONTROLLERS", "observer_names", "controller_names", "Variant",
           "fault_onsets", "segment_response_time", "run_comparison", "variant_metrics"]

#: the paper's variants. "fafe-zeta0": FAFE's observer designed on its own for zeta = 0
#: (observer.law = "fafe", zeta = 0), next to "conventional" (the FAFE's gains with zeta = 0,
#: the paper's comparison). Any registered law can be compared (:func:`observer_names`,
#: :func:`controller_names`).
OBSERVERS = ("fafe", "conventional", "fafe-zeta0")
CONTROLLERS = ("nftsm", "ntsm", "smc", "pd")


def observer_names() -> tuple[str, ...]:
    """Every observer a comparison accepts: the registered laws (``eso`` is the bandwidth
    extended-state observer, estimation/eso.py) and ``fafe-zeta0``."""
    from ..estimation.fafe import OBSERVERS as registry

    names = tuple(registry.names())
    # "fafe-zeta0": the comparison's variant, FAFE's design for zeta = 0 (not a law of its own)
    return (*names, "fafe-zeta0")


def controller_names() -> tuple[str, ...]:
    """Every controller law a comparison accepts (the registry's)."""
    from ..control import CONTROLLERS as registry

    return registry.names()


#: s, window after a mode switch in which the estimation transient peak is measured
SWITCH_WINDOW = 0.1


def fault_onsets(t, g, ratio: float = 20.0, tol: float = 1e-9) -> list[tuple[float, list[int]]]:
    """Discontinuities of g: ``[(t_onset, [channels that jump]), ...]``.

    A jump between samples k and k+1 of channel c is a step |g[k+1] - g[k]| larger than
    ``ratio`` times both neighbouring steps (and than ``tol``); the onset time is t[k+1], the
    first sample of the new segment. A nonzero g(0) counts as an onset at t[0].
    """
    t = np.asarray(t, float)
    g = np.asarray(g, float)
    if g.ndim == 1:
        g = g[:, None]
    d = np.abs(np.diff(g, axis=0))
    found: dict[int, list[int]] = {}
    for c in range(g.shape[1]):
        if abs(g[0, c]) > tol:
            found.setdefault(-1, []).append(c)
        dc = d[:, c]
        left = np.concatenate([[0.0], dc[:-1]])
        right = np.concatenate([dc[1:], [0.0]])
        jump = (dc > tol) & (dc > ratio * left) & (dc > ratio * right)
        for k in np.flatnonzero(jump):
            found.setdefault(int(k), []).append(c)
    return [(float(t[k + 1]), sorted(ch)) for k, ch in sorted(found.items())]


def segment_response_time(t, err, amplitude, t_onset, t_end=math.inf, fraction=0.1):
    """Time after ``t_onset`` for |err| to enter and stay within ``fraction * amplitude`` on
    [t_onset, t_end); None when it is outside at the last sample before ``t_end``."""
    t = np.asarray(t, float)
    err = np.abs(np.asarray(err, float))
    sel = (t >= t_onset) & (t < t_end)
    if not sel.any() or not np.all(np.isfinite(err[sel])):
        return None
    ts, es = t[sel], err[sel]
    outside = np.flatnonzero(es > fraction * amplitude)
    if outside.size == 0:
        return 0.0
    k = outside[-1] + 1
    return float(ts[k] - t_onset) if k < ts.size else None


@dataclass
class Variant:
    """One observer x controller run of a comparison."""

    label: str
    observer: str
    controller: str
    scenario: Scenario
    result: object
    tuning: str
    metrics: dict = field(default_factory=dict)


def _check_names(observers, controllers):
    """The stripped names, or UsageError naming the parameter (``observers``/``controllers``)
    as the library's caller wrote it; the CLI words it as its flags."""
    obs = [o.strip() for o in observers if o.strip()]
    ctl = [c.strip() for c in controllers if c.strip()]
    vo, vc = observer_names(), controller_names()
    if not obs:
        raise UsageError(f"observers: empty; give one or more of {', '.join(vo)}")
    if not ctl:
        raise UsageError(f"controllers: empty; give one or more of {', '.join(vc)}")
    for kind, names, valid in (("observers", obs, vo), ("controllers", ctl, vc)):
        for nm in names:
            if nm not in valid:
                raise UsageError(f"{kind}: unknown {kind[:-1]} {nm!r}; valid: "
                                 f"{', '.join(valid)}")
        if len(set(names)) != len(names):
            raise UsageError(f"{kind}: {','.join(names)} repeats a name; give each once")
    return obs, ctl


def run_comparison(scenario: Scenario | str, observers: Sequence[str] = OBSERVERS,
                   controllers: Sequence[str] = CONTROLLERS, seed: int | None = None, *,
                   horizon: float | None = None, tune: bool = True,
                   extra: Sequence[tuple[str, str, str, dict]] = ()) -> list[Variant]:
    """Simulate every observer x controller variant on one identical mode path.

    Parameters
    ----------
    scenario : Scenario or str
    observers, controllers : names from :func:`observer_names`, :func:`controller_names`
        (default: the paper's, :data:`OBSERVERS`, :data:`CONTROLLERS`)
    seed : int, optional
        Overrides ``simulation.seed``; the path of run 0 of that seed is used by all variants.
    horizon : float, optional
        Overrides ``simulation.horizon`` (s).
    tune : bool
        Apply :func:`tune_baselines` to the baselines (module docstring).
    extra : (label, observer, controller, controller overrides) tuples
        Further variants with the given controller fields and no tuning.

    Returns
    -------
    list of Variant, in the order observers x controllers, then ``extra``; each has its
    metrics (:func:`variant_metrics`).
    """
    from ..api import prepare, switch_law

    obs, ctl = _check_names(observers, controllers)
    base_sc, base_pb = prepare(scenario, seed=seed, horizon=horizon)
    seed = base_sc.simulation.seed
    base_law = base_sc.controller.law
    _, _, _, path = base_pb.draw_run(seed, 0)
    rule = tune_baselines(base_sc.controller, base_pb.x0, base_pb.xd,
                          base_sc.simulation.settle_band)
    specs = [(f"{o}+{c}", o, c, None) for o in obs for c in ctl] + list(extra)
    # build every problem first: bad input fails before anything is simulated or written
    built = []
    for label, o, c, over in specs:
        sc = base_sc.model_copy(deep=True)
        sc.base_dir = base_sc.base_dir
        if o == "fafe-zeta0":
            sc.observer = switch_law(sc.observer, "observer", "fafe")
            sc.observer.zeta = 0.0
        elif o != sc.observer.law:
            sc.observer = switch_law(sc.observer, "observer", o)
        if c != sc.controller.law:
            sc.controller = switch_law(sc.controller, "controller", c)
        if over is not None:
            for kk, v in over.items():
                setattr(sc.controller, kk, v)
            how = ("given: " + " ".join(f"{kk}={v}" for kk, v in over.items()) if over
                   else "scenario gains, no tuning")
        elif tune:
            how = _apply_tuning(sc, c, rule, base_law)
        else:
            how = "scenario"
        _, pb = prepare(sc)
        built.append((label, o, c, sc, pb, how))
    out = []
    results = _simulate_all([b[4] for b in built], seed, path)
    for (label, o, c, sc, _pb, how), res in zip(built, results, strict=True):
        v = Variant(label, o, c, sc, res, how)
        v.metrics = variant_metrics(res)
        out.append(v)
    return out


_JOBS: tuple | None = None  # (problems, seed, path) of _simulate_all, for its forked workers


def _served_workers(problems) -> int:
    """How many processes run the variants: one per core when every variant is served by
    the numpy reference loop (its structure's kernel not compiled yet: a newcomer's first
    ``reproduce`` or ``compare``), on Linux, from a single-threaded process (fork), unless
    ``MJFTC_SERVE_PROCESSES=0``; else 1 (the kernel runs a variant in milliseconds)."""
    import os
    import sys
    import threading

    from ..sim.engine import choose_engine

    if (len(problems) < 2 or sys.platform != "linux" or threading.active_count() > 1
            or os.environ.get("MJFTC_SERVE_PROCESSES", "1") in ("0", "")):
        return 1
    # decided here, before the fork, as simulate_problem decides (and starts the kernel's
    # background compile once): the workers inherit the decision, so no variant mixes
    if any(choose_engine(pb, 1) != "reference" for pb in problems):
        return 1
    return min(len(problems), len(os.sched_getaffinity(0)))


def _simulate_one(i: int):
    """Variant ``i`` of :data:`_JOBS` in a forked worker; its problem is put back by the
    parent (not sent through the pipe)."""
    import dataclasses

    from ..sim.engine import simulate_problem

    problems, seed, path = _JOBS
    res = simulate_problem(problems[i], seed=seed, paths=[path])
    return dataclasses.replace(res, problem=None)


def _simulate_all(problems, seed: int, path) -> list:
    """Each problem simulated on the one mode path ``path``: in order, by this process, or
    by :func:`_served_workers` forked processes when the numpy reference loop serves them
    (14 variants of the paper: about 1.8 s each on that loop; the results are the same
    bits either way, tested)."""
    import dataclasses
    import multiprocessing

    from ..sim.engine import simulate_problem

    workers = _served_workers(problems)
    if workers <= 1:
        return [simulate_problem(pb, seed=seed, paths=[path]) for pb in problems]
    global _JOBS
    _JOBS = (problems, seed, path)
    try:
        with multiprocessing.get_context("fork").Pool(workers) as pool:
            done = pool.map(_simulate_one, range(len(problems)), chunksize=1)
    finally:
        _JOBS = None
    return [dataclasses.replace(r, problem=pb) for r, pb in zip(done, problems, strict=True)]


def _none(x):
    return None if x is None or not np.isfinite(x) else float(x)


def variant_metrics(res, q: int = 0) -> dict:
    """The comparison metrics of run ``q`` (module docstring, ``comparison.csv`` columns)."""
    pb = res.problem
    sc = pb.scenario
    t = res.t
    T = pb.horizon
    k = pb.second_order.k
    names = pb.system.state_names[:k]
    x, g, gh, u = res.x[q], res.g[q], res.ghat[q], res.u[q]
    xd = pb.xd
    band = sc.simulation.settle_band
    m: dict = {"diverged": bool(res.diverged[q]), "seed": int(res.seed)}
    onsets = fault_onsets(t, g)
    switches = np.asarray(res.paths[q].times[1:], float)
    resp = {}
    for j, (t0, chans) in enumerate(onsets):
        t1 = onsets[j + 1][0] if j + 1 < len(onsets) else math.inf
        later = switches[switches > t0]
        if later.size:
            t1 = min(t1, float(later[0]))
        seg = (t >= t0) & (t < t1)
        per = {}
        for c in chans:
            amp = float(np.nanmax(np.abs(g[seg, c])))
            per[c + 1] = segment_response_time(t, g[:, c] - gh[:, c], amp, t0, t1)
        worst = None if any(v is None for v in per.values()) else max(per.values())
        resp[t0] = {"worst": worst, "per_channel": per}
    m["onsets"] = [t0 for t0, _ in onsets]
    m["response"] = resp
    egc = np.abs(g - gh)
    peaks = [np.nanmax(egc[(t >= ts) & (t < ts + SWITCH_WINDOW)]) for ts in switches
             if np.any((t >= ts) & (t < ts + SWITCH_WINDOW))]
    m["switch_est_peak"] = _none(max(peaks)) if peaks else None
    late = t >= 0.3 * T
    egn = np.linalg.norm(g - gh, axis=1)
    gn = np.linalg.norm(g, axis=1)
    m["ss_est_rms"] = _none(rms(egn[late]))
    m["ss_est_rel"] = _none(rms(egn[late]) / rms(gn[late])) if rms(gn[late]) > 0 else None
    z1 = x[:, :k] - xd
    st, os_ = {}, {}
    for a in range(k):
        st[names[a]] = settling_time(t, x[:, a], xd[a], band)
        os_[names[a]] = _none(overshoot(x[:, a], xd[a]))
    m["settle"] = st
    m["settle_max"] = None if any(v is None for v in st.values()) else max(st.values())
    m["overshoot"] = os_
    zn = np.linalg.norm(z1, axis=1)
    m["z1_late_max"] = _none(np.nanmax(np.abs(z1[late])))
    m["iae"] = _none(iae(t, zn))
    m["ise"] = _none(ise(t, zn))
    un2 = np.sum(u**2, axis=1)
    m["energy"] = _none(np.trapezoid(un2, t))
    m["u_peak"] = _none(np.nanmax(np.abs(u)))
    dur = t[-1] - t[0]
    m["chattering"] = _none(np.sum(total_variation(u)) / dur)
    prm = pb.draw_run(res.seed, int(res.runs[q]))[2]
    f = pb.signals.evaluate("f", t, prm if len(prm) else None)
    m["chattering_net"] = _none(np.sum(total_variation(u + f)) / dur)
    ok = np.isfinite(u).all(axis=1)
    m["hf_share"] = _none(hf_share(t[ok], u[ok])) if ok.sum() > 3 else None
    m["settle_band"] = band
    m["horizon"] = T
    return m
