"""Batched sampled-data simulation: one entry point, a single run being the batch of one."""

from __future__ import annotations

import os
import sys
import threading
from collections.abc import Sequence

import numpy as np

from ..control import PACKAGED
from ..errors import UsageError
from ..estimation.adaptive import discretize_observer
from ..model.markov import ModePath, run_rngs
from ..scenario.assemble import Problem, mode_path_arrays
from .kernel.args import KernelArgs
from .kernel.codegen import Structure, block_for, is_compiled, is_loaded, kernel_for
from .kernel.lanes import LANES
from .kernel.pipeline import run_segments
from .result import SimResult

__all__ = ["simulate_problem", "kernel_cached", "choose_engine", "ENGINES"]

_MEMO: dict = {}
_MEMO_SIZE = 16


def _memo(tag: str, parts: tuple, fn):
    """fn() cached by the *content* of ``parts`` (arrays and scalars): repeated simulations of
    one problem (benchmarks, comparisons, campaign chunks) skip the observer's matrix
    exponentials and the signal table (10 ms of a 40 ms single run, measured), and a
    changed input can never hit a stale entry."""
    import hashlib

    h = hashlib.blake2b(tag.encode(), digest_size=16)
    for x in parts:
        a = np.asarray(x)
        h.update(str((a.dtype.str, a.shape)).encode())
        h.update(np.ascontiguousarray(a).tobytes())
    key = h.digest()
    hit = _MEMO.get(key)
    if hit is None:
        hit = fn()
        if len(_MEMO) >= _MEMO_SIZE:
            _MEMO.pop(next(iter(_MEMO)))
        _MEMO[key] = hit
    return hit


_POOL = threading.local()
#: records up to this size are reused between calls of a thread (campaign chunks)
POOL_MAX_BYTES = 64 * 2**20


def _buffer(name: str, shape: tuple, dtype=np.float64) -> np.ndarray:
    """np.empty(shape, dtype), or the buffer of the same name and shape from an earlier call
    of this thread if nothing refers to it any more (its SimResult and every view of it are
    gone). A campaign's chunks all have the same shape; fresh memory costs page faults and
    zeroing by the OS on every chunk (clear_page was 4 % of a campaign's CPU, perf). Only
    buffers up to POOL_MAX_BYTES are kept, one per name: memory held stays bounded."""
    dt = np.dtype(dtype)
    pool = _POOL.__dict__.setdefault("buffers", {})
    a = pool.get(name)
    # references: the pool's dict, the name a, getrefcount's argument
    if a is not None and a.shape == shape and a.dtype == dt and sys.getrefcount(a) <= 3:
        return a
    a = np.empty(shape, dt)
    if a.nbytes <= POOL_MAX_BYTES:
        pool[name] = a
    else:
        pool.pop(name, None)
    return a


def entry_kinds(M: np.ndarray) -> np.ndarray:
    """Per entry of the mode stack M (N, a, b): 0 zero in every mode, 1 one value in every
    mode, 2 varying. The kernel skips the zeros and broadcasts the constants."""
    same = np.all(M == M[:1], axis=0)
    return np.where(same, np.where(M[0] != 0, 1, 0), 2).astype(np.int8)


def specialize_mode() -> str:
    """``MJFTC_KERNEL_SPECIALIZE``: "always" (``1``: every kernel specialised on the entry
    kinds, compiled in the foreground if need be), "never" (``0``), or "auto" (unset: single
    runs on the general kernel; a campaign on the specialised one when it is compiled,
    :func:`mjftc.campaign.runner._specialized`)."""
    v = os.environ.get("MJFTC_KERNEL_SPECIALIZE", "")
    return "auto" if v == "" else ("never" if v == "0" else "always")


def specialize_default() -> bool:
    """Whether a kernel is specialised unless the caller says (``specialize_mode() ==
    "always"``; default: the general kernel)."""
    return specialize_mode() == "always"


def structure(problem: Problem, observer=None, specialize: bool | None = None
              ) -> tuple[Structure, list[np.ndarray]]:
    """What the compiled kernel of ``problem`` depends on (see :mod:`.codegen`), and the
    entry kinds of its matrices (run-time arguments of the kernel's generic branch).
    ``observer``: its (Phi, Gu, Ge, Kg) if the caller has them.

    By default the structure is the general one: dimensions, signal counts, plant kind and
    laws, never values, so any value edit reuses the compiled kernel. ``specialize``
    (default :func:`specialize_default`) adds the entry kinds: zeros left out and constants
    hoisted, 1.2-1.6x less CPU per step on the paper scenario (docs/PERFORMANCE.md), but a
    value edit that turns an entry zero, or equal in every mode, is then a new structure."""
    sysm, so = problem.system, problem.second_order
    Phi, Gu, Ge, Kg = observer if observer is not None else _observer(problem)
    s = problem.signals
    kinds = [entry_kinds(M) for M in (sysm.A, sysm.B, sysm.F, sysm.C, Kg, Phi, Gu, Ge,
                                      so.A21, so.A22, so.F2, so.B2pinv)]
    spec = specialize_default() if specialize is None else bool(specialize)
    if own_template(problem):
        spec = False  # a scalar template: no entry kinds to specialise on
    st = Structure.of(
        n=sysm.n, m=sysm.m, r=sysm.r, p=sysm.C.shape[1], kk=so.k,
        nsig_f=s.channels["f"].stop - s.channels["f"].start,
        nsig_g=s.channels["g"].stop - s.channels["g"].start, kinds=kinds if spec else None,
        laws=kernel_laws(problem.controller.name), observer=problem.scenario.observer.law,
        plant=problem.scenario.plant.kind)
    return st, kinds


def own_template(problem: Problem) -> bool:
    """Whether the plant kind brings its own kernel template (the rotor vehicle's,
    :mod:`.kernel.template_rotors`; :func:`.rotor_engine.simulate_rotors` runs it)."""
    from ..model.plants import PLANTS

    return getattr(PLANTS.get(problem.scenario.plant.kind), "kernel_template", None) is not None


def kernel_laws(law: str) -> tuple[str, ...]:
    """The controller laws one kernel serves: every packaged law (so the variants of a
    comparison share one compiled kernel), and ``law`` if it is not one of them."""
    return PACKAGED if law in PACKAGED else (*PACKAGED, law)


def _observer(problem: Problem):
    sysm, g = problem.system, problem.gains
    Kg = np.einsum("ab,ibp->iap", g.Lambda, g.T)  # Lambda T_i
    Phi, Gu, Ge = _memo("observer", (sysm.A, sysm.B, sysm.C, sysm.F, g.L, Kg, g.zeta,
                                     problem.Ts),
                        lambda: discretize_observer(sysm.A, sysm.B, sysm.C, sysm.F, g.L, Kg,
                                                    g.zeta, problem.Ts))
    return Phi, Gu, Ge, Kg


def _snap_to_breaks(t: np.ndarray, breaks: np.ndarray, tol: float) -> np.ndarray:
    """``t`` with every entry within ``tol`` of a signal break replaced by the break: the
    grid's left-limit table then takes the piece ending there even where the grid time
    is a rounding off the break (the kernel's steps end on the break itself)."""
    if breaks.size == 0:
        return t
    i = np.clip(np.searchsorted(breaks, t), 1, breaks.size) - 1
    out = t.copy()
    for j in (i, np.minimum(i + 1, breaks.size - 1)):
        near = np.abs(breaks[j] - t) <= tol
        out[near] = breaks[j][near]
    return out


def kernel_cached(problem: Problem) -> bool:
    """Whether the kernel of ``problem``'s structure is compiled (loaded or in numba's disk
    cache). It compiles once per structure and machine, about a minute on this kind of
    machine; the CLI says so before it happens."""
    refuse_reference_only(problem)
    return is_compiled(structure(problem)[0])


def _draws(problem: Problem, seed: int, idx: np.ndarray, paths, upto: int | None = None):
    """Initial states (n, R), parameters (P, R) and mode paths of runs ``idx``: all of
    them, or only the first ``upto`` (the rest by :func:`_draw_into`, ``_segments``)."""
    R = len(idx)
    x0 = np.empty((problem.system.n, R))
    prm = np.zeros((max(len(problem.param_names), 1), R))
    drawn: list = [None] * R
    _draw_into(problem, seed, idx, paths, 0, R if upto is None else upto, x0, prm, drawn)
    return x0, prm, drawn


def _draw_into(problem: Problem, seed: int, idx: np.ndarray, paths, lo: int, hi: int,
               x0: np.ndarray, prm: np.ndarray, drawn: list) -> None:
    """The draws of runs ``idx[lo:hi]`` into columns lo..hi-1 of x0 and prm and entries of
    ``drawn`` (:func:`_draws`, a part at a time)."""
    npar = len(problem.param_names)
    for q, rng in zip(range(lo, hi), run_rngs(seed, idx[lo:hi]), strict=True):
        _, xi, pi, path = problem.draw_run(seed, int(idx[q]), rng=rng)
        x0[:, q] = xi
        if npar:
            prm[:, q] = pi
        drawn[q] = path if paths is None else paths[q]


def _signal_tables(problem: Problem, prm0: np.ndarray):
    """(tab_g, tab_f, tab_gl, tab_fl): the time-only signals on the half-step grid, and their
    left limits (a step's end), shared by all runs (KernelArgs)."""
    s, Ts, K = problem.signals, problem.Ts, problem.nsteps
    S = int(problem.scenario.simulation.substeps)
    if problem.per_run_signals:
        return (np.zeros((1, 1)),) * 4

    def table():
        tj = np.arange(2 * S * (K + 1) + 1) * (0.5 * Ts / S)
        tl = _snap_to_breaks(tj, s.breaks(), 1e-9 * Ts / S)
        return tuple(np.ascontiguousarray(s.evaluate(ch, tt, prm0, left=lf))
                     for ch, tt, lf in (("g", tj, False), ("f", tj, False),
                                        ("g", tl, True), ("f", tl, True)))

    return _memo("signals", (*s.content(), prm0, Ts, K, S), table)


#: at most this many runs are served by the numpy reference loop while the kernel of a new
#: structure compiles (about 1.5 s a run of the paper against a compile of about a minute)
SERVE_RUNS = 4
ENGINES = ("auto", "kernel", "reference")


_DECIDED: dict[str, str] = {}


def default_engine() -> str:
    """``MJFTC_ENGINE`` from the environment (auto, kernel or reference), default auto."""
    return os.environ.get("MJFTC_ENGINE", "auto") or "auto"


def refuse_reference_only(problem: Problem) -> None:
    """UsageError for the compiled kernel or a campaign of a problem only the numpy loop can
    run (a plant kind or a controller law without kernel code: :func:`~.reference.
    reference_run` only, a few runs at a time)."""
    why = problem.reference_only
    if why is not None:
        raise UsageError(f"{problem.scenario.name}: {why}; the numpy loop runs it, "
                         f"at most {SERVE_RUNS} runs at a time (mjftc simulate, mjftc compare, "
                         "mjftc.simulate), not yet a campaign")


def choose_engine(problem: Problem, n_runs: int, engine: str | None = None) -> str:
    """"kernel" or "reference" for ``n_runs`` runs of ``problem`` (``engine`` None: the
    :func:`default_engine`). ``auto``: the kernel if it is compiled (loaded, or in numba's
    disk cache) or the batch is larger than :data:`SERVE_RUNS`; otherwise the reference
    loop, and the kernel starts compiling in a background process
    (:func:`~.kernel.background.compile_in_background`) so that the next command finds it.
    The first answer for a structure holds for the rest of the process, so one command
    (a comparison's variants) never mixes the two engines whatever the timing."""
    if problem.reference_only is not None:
        # only the numpy loop has its code: asked for the kernel, or for more runs than the
        # loop serves, it says so; otherwise (MJFTC_ENGINE notwithstanding) it runs there
        if engine == "kernel" or n_runs > SERVE_RUNS:
            refuse_reference_only(problem)
        return "reference"
    engine = default_engine() if engine is None else engine
    if engine not in ENGINES:
        raise UsageError(f"engine = {engine!r} (or MJFTC_ENGINE): must be one of "
                         f"{', '.join(ENGINES)}")
    if engine != "auto":
        return engine
    if n_runs > SERVE_RUNS or n_runs == 0:
        return "kernel"
    st = structure(problem)[0]
    hit = _DECIDED.get(st.key)
    if hit is None:
        hit = "kernel" if is_compiled(st) else "reference"
        if hit == "reference":
            from .kernel.background import compile_in_background

            compile_in_background(problem, st)
        _DECIDED[st.key] = hit
    return hit


def simulate_problem(
    problem: Problem,
    *,
    seed: int,
    runs: Sequence[int] | int = 1,
    record_every: int = 1,
    paths: list[ModePath] | None = None,
    engine: str | None = None,
    specialize: bool | None = None,
) -> SimResult:
    """Simulate runs ``runs`` (indices, or a count from 0) of ``problem``.

    Each run draws its initial mode, perturbations, parameters and mode path from its own
    generator ``run_rng(seed, index)``; ``paths`` overrides the sampled mode paths (tests,
    comparisons on one identical path). ``engine``: "kernel" (the compiled batch kernel,
    compiled first if this structure is new), "reference" (the numpy loop, one run at a
    time) or "auto" (:func:`choose_engine`: what gives the first result soonest); None:
    ``MJFTC_ENGINE`` or auto. ``specialize``: the kernel specialised on the entry kinds
    (default :func:`specialize_default`; see :func:`structure`).

    Returns
    -------
    SimResult
        Arrays shaped (runs, time, ...), recorded every ``record_every`` control samples.
    """
    from .budget import check_budget, estimate

    R = int(runs) if isinstance(runs, (int, np.integer)) else len(runs)
    # before any allocation: a rate of 1e9 Hz or a horizon of 1e9 s ends here, in one line
    check_budget(estimate(problem, R, record_every), problem, R)
    idx = np.arange(runs) if isinstance(runs, (int, np.integer)) else np.asarray(runs, int)
    if choose_engine(problem, R, engine) == "reference":
        return _served(problem, seed, idx, record_every, paths)
    sysm, g, so, s = problem.system, problem.gains, problem.second_order, problem.signals
    n, m, r = sysm.n, sysm.m, sysm.r
    Ts, K = problem.Ts, problem.nsteps
    Phi, Gu, Ge, Kg = _observer(problem)
    st, kinds = structure(problem, (Phi, Gu, Ge, Kg), specialize=specialize)
    if not is_loaded(st):
        from .kernel.background import wait_for

        wait_for(st)  # a background compile of it is running: load its result
    if own_template(problem):
        from .rotor_engine import simulate_rotors

        return simulate_rotors(problem, st, kernel_for(st), seed, idx, record_every, paths)
    # the draws: all of them first, or (a large batch on several threads) the first
    # segment, the rest while the kernel runs the blocks drawn (_segments)
    first = _first_segment(R, paths)
    x0, prm, drawn = _draws(problem, seed, idx, paths, first)
    pt, pm, poff = _segment_paths(drawn[:first], 0, R)
    nrec = K // record_every + 1
    # the kernel writes (time, component, run), runs innermost like its lanes; users get
    # (run, time, component) views of the same memory
    o = {nm: _buffer(nm, shape, dt) for nm, shape, dt in (
        ("mode", (nrec, R), np.int64), ("x", (nrec, n, R), np.float64),
        ("xhat", (nrec, n, R), np.float64), ("g", (nrec, r, R), np.float64),
        ("ghat", (nrec, r, R), np.float64), ("u", (nrec, m, R), np.float64))}
    status, dstep, dstate = (np.empty(R, np.int64) for _ in range(3))
    breaks = s.breaks()
    tab_g, tab_f, tab_gl, tab_fl = _signal_tables(
        problem, prm[:, 0] if R else np.zeros(prm.shape[0]))
    ctrl = problem.controller
    fl = _flight_args(problem, seed, idx, drawn[:first], nrec, R)
    ka = KernelArgs(
        A=sysm.A, B=sysm.B, F=sysm.F, C=sysm.C, Phi=Phi, Gu=Gu, Ge=Ge, K=Kg,
        zeta=float(g.zeta), law=st.laws.index(ctrl.name), A21=so.A21, A22=so.A22,
        B2pinv=so.B2pinv, F2=so.F2, xd=ctrl.xd, cvals=np.ascontiguousarray(ctrl.kernel_values()),
        code=s.code, consts=s.consts, starts=s.starts, cstarts=s.cstarts,
        g0=s.channels["g"].start, g1=s.channels["g"].stop, f0=s.channels["f"].start,
        f1=s.channels["f"].stop, params=prm, per_run_signals=problem.per_run_signals,
        tab_g=tab_g, tab_f=tab_f, tab_gl=tab_gl, tab_fl=tab_fl,
        brk=np.append(breaks[breaks > 0], np.inf), path_t=pt, path_m=pm, path_off=poff,
        x0=np.ascontiguousarray(x0),
        xhat0=np.repeat(problem.xhat0[:, None], R, axis=1),
        ghat0=np.repeat(problem.ghat0[:, None], R, axis=1),
        Ts=Ts, nsteps=K, S=int(problem.scenario.simulation.substeps),
        rec_every=int(record_every), bound=float(problem.scenario.simulation.divergence_bound),
        o_mode=o["mode"], o_x=o["x"], o_xhat=o["xhat"], o_g=o["g"], o_ghat=o["ghat"],
        o_u=o["u"], status=status, div_step=dstep, div_state=dstate,
        **dict(zip(("kA", "kB", "kF", "kC", "kK", "kPhi", "kGu", "kGe", "kA21", "kA22", "kF2",
                    "kB2"), kinds, strict=True)),
        **fl,
    )
    run_segments(block_for(st), _segments(problem, seed, idx, ka, first, x0, prm, drawn),
                 -(-R // LANES))
    view = {k: v.transpose(2, 0, 1) for k, v in o.items() if k != "mode"}
    plant = None
    if fl["flight"]:
        # what the computer believed, as the numpy loop records it (_served): a linear
        # plant's state is the design state, its command u itself, never clipped
        plant = {"x": np.zeros((R, nrec, 0)), "x_names": (), "command": view["u"].copy(),
                 "command_names": tuple(sysm.input_names),
                 "believed": np.ascontiguousarray(fl["o_bel"].T),
                 "saturated": np.zeros((R, nrec), bool)}
    return SimResult(
        problem=problem, seed=int(seed), runs=idx, t=np.arange(nrec) * record_every * Ts,
        mode=o["mode"].T, **view, diverged=status.astype(bool),
        div_step=dstep, div_state=dstate, paths=drawn, record_every=int(record_every),
        plant=plant)


def _first_segment(R: int, paths) -> int:
    """How many runs are drawn before the kernel starts: all of them, or for a batch of at
    least :data:`PIPELINE_MIN_RUNS` runs (sampled paths, several threads) the first
    :data:`FIRST_SEGMENT` (kernel/pipeline.py)."""
    import numba

    if paths is not None or R < PIPELINE_MIN_RUNS or numba.get_num_threads() <= 1:
        return R
    return FIRST_SEGMENT


#: a batch of at least this many runs on more than one thread draws its runs while the
#: kernel runs the blocks already drawn (kernel/pipeline.py); a smaller one draws them all
#: first. The first segment is two blocks (2 LANES runs); each later one doubles, so the
#: blocks drawn stay ahead of the threads (a paper run's draws take about 40 us, its
#: kernel 0.7 ms on one thread) and a batch has few segments (12 for 10^5 runs).
PIPELINE_MIN_RUNS = 128
FIRST_SEGMENT = 32


def _segment_paths(part: list, lo: int, R: int):
    """Mode path arrays (times, modes, offsets) for the kernel of ``part``, the paths of
    runs lo..lo+len(part)-1 of R: the offsets array has R + 1 entries, those of these runs
    set, the others never read by their blocks."""
    t, md, off = mode_path_arrays(part)
    if lo == 0 and len(part) == R:
        return t, md, off
    full = np.empty(R + 1, np.int64)
    full[lo:lo + len(part) + 1] = off
    return t, md, full


def _segments(problem: Problem, seed: int, idx: np.ndarray, ka: KernelArgs, first: int,
              x0: np.ndarray, prm: np.ndarray, drawn: list):
    """(b0, b1, args) of kernel/pipeline.run_segments: the first segment's blocks (drawn
    already), then each later segment drawn (into x0, prm and ``drawn``, the arrays ``ka``
    holds) with its mode paths, twice as many runs as the one before."""
    import dataclasses

    R = len(idx)
    yield 0, -(-first // LANES), ka.values()
    lo, size = first, first
    while lo < R:
        hi = min(R, lo + size)
        _draw_into(problem, seed, idx, None, lo, hi, x0, prm, drawn)
        pt, pm, poff = _segment_paths(drawn[lo:hi], lo, R)
        mine = dict(path_t=pt, path_m=pm, path_off=poff)
        if ka.flight:
            mine.update(_believed_arrays(problem, drawn, lo, hi, R))
        yield lo // LANES, -(-hi // LANES), dataclasses.replace(ka, **mine).values()
        lo, size = hi, 2 * size


def _believed_arrays(problem: Problem, drawn: list, lo: int, hi: int, R: int) -> dict:
    """The believed mode paths of runs lo..hi-1 as the kernel's bpath arrays."""
    from ..model.mode_information import believed_path

    mi = problem.scenario.mode_information
    bt, bm, boff = _segment_paths([believed_path(pa, mi) for pa in drawn[lo:hi]], lo, R)
    return dict(bpath_t=bt, bpath_m=bm, bpath_off=boff)


def _flight_args(problem: Problem, seed: int, idx: np.ndarray, drawn, nrec: int,
                 R: int) -> dict:
    """The linear kernel's flight arguments (:class:`.kernel.args.KernelArgs`, the
    template's docstring): for an idealised problem (ideal sensors, known mode) the flag off
    and placeholders; otherwise the believed paths (of the runs drawn so far, ``drawn``: a
    first segment of the R runs, or all of them), the IMU's scales and channels, the delay
    and the draws' keys."""
    from ..model.plants import PLANTS
    from ..model.sensors import imu_scales

    sc = problem.scenario
    i3 = np.zeros(3, np.int64)
    if problem.idealised:
        return dict(flight=False, bpath_t=np.zeros(1), bpath_m=np.zeros(1, np.int64),
                    bpath_off=np.zeros(R + 1, np.int64), imu=False, imu_ang=i3, imu_rate=i3,
                    sig_g=0.0, walk=0.0, sig_a=0.0, dly=0, seed=int(seed),
                    runs=np.zeros(1, np.int64), o_bel=np.zeros((1, 1), np.int64))
    bel = _believed_arrays(problem, drawn, 0, len(drawn), R)
    sens = sc.sensors
    imu = sens.model == "imu"
    sig_g, walk, sig_a = imu_scales(sens, problem.Ts) if imu else (0.0, 0.0, 0.0)
    ang, rate = (PLANTS.get(sc.plant.kind).imu_channels(sc.plant) if imu else (i3, i3))
    return dict(flight=True, **bel, imu=imu,
                imu_ang=np.asarray(ang, np.int64), imu_rate=np.asarray(rate, np.int64),
                sig_g=float(sig_g), walk=float(walk), sig_a=float(sig_a),
                dly=int(sens.delay_samples), seed=int(seed),
                runs=np.ascontiguousarray(idx, np.int64),
                o_bel=_buffer("bel", (nrec, R), np.int64))


def _served(problem: Problem, seed: int, idx: np.ndarray, record_every: int,
            paths) -> SimResult:
    """Runs ``idx`` by the numpy reference loop, in the kernel's result layout."""
    from .reference import reference_run

    K = problem.nsteps
    sl = slice(0, K + 1, int(record_every))
    refs = []
    with np.errstate(all="ignore"):  # a diverging run overflows before it is stopped
        for q, run in enumerate(idx):
            refs.append(reference_run(problem, seed, int(run),
                                      None if paths is None else paths[q]))

    def stack(name):
        return np.stack([getattr(rf, name)[sl] for rf in refs]) if refs else None

    div_step = np.array([rf.div_step for rf in refs], np.int64)
    n = problem.system.n
    x = stack("x")
    plant = None
    if x.shape[2] > n or not problem.idealised:
        # a vehicle beyond the design model: x is its design-state part (what xhat
        # estimates), the rest of its record goes to ``plant``
        r0 = refs[0]
        plant = {"x": x[:, :, n:].copy(), "x_names": tuple(r0.state_names[n:]),
                 "command": stack("command"), "command_names": tuple(r0.command_names),
                 "believed": stack("believed").astype(np.int64),
                 "saturated": stack("saturated").astype(bool)}
        x = np.ascontiguousarray(x[:, :, :n])
    return SimResult(
        problem=problem, seed=int(seed), runs=idx, t=np.arange(K // record_every + 1)
        * record_every * problem.Ts, mode=stack("mode").astype(np.int64), x=x,
        xhat=stack("xhat"), g=stack("g"), ghat=stack("ghat"), u=stack("u"),
        diverged=div_step >= 0, div_step=div_step,
        div_state=np.array([rf.div_state for rf in refs], np.int64),
        paths=[rf.path for rf in refs],
        record_every=int(record_every), engine="reference", plant=plant)
