"""Resource estimates before any allocation: memory, disk and time of a simulation or a
campaign, from horizon x control rate x substeps x runs, against what the machine has.

A control rate of 1e9 Hz, a horizon of 1e9 s or generator rates of 1e9 would otherwise ask
numpy for terabytes (an allocation error) or sample mode paths for hours while memory
grows; here they end in one line with the numbers before anything is allocated or written.
The estimates are upper bounds of the arrays the engine allocates (:func:`simulate_problem`'s
record, the signal tables, the mode paths) and of the store (uncompressed); the time is a
coarse figure (``RUN_STEP_SECONDS`` per run and RK4 substep and core, docs/PERFORMANCE.md's
1.8e7 trajectory-steps/s on 2 cores, and ``SWITCH_SECONDS`` per sampled mode switch).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from ..errors import ScenarioError

__all__ = ["Estimate", "estimate", "check_budget", "available_memory", "TIME_LIMIT"]

RUN_STEP_SECONDS = 1e-7  #: one run, one RK4 substep, one core (measured 1.1e-7, paper)
SWITCH_SECONDS = 1e-6  #: sampling one mode switch (Python loop of Generator.sample_path)
SWITCH_BYTES = 96  #: one switch of a path while it is sampled (two Python list entries)
#: a job estimated longer than this is refused (s): 10 days of this machine's cores
TIME_LIMIT = 10 * 86400.0
#: the share of the available memory a job may plan to use (the rest: the interpreter,
#: the libraries, the other processes of the machine)
MEMORY_FRACTION = 0.8


def available_memory() -> int:
    """Bytes of memory available to a new allocation: MemAvailable of /proc/meminfo, else
    the physical memory (os.sysconf)."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        return 2**63 - 1


def _size(b: float) -> str:
    for unit, f in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6)):
        if b >= f:
            return f"{b / f:.3g} {unit}"
    return f"{b / 1e3:.3g} kB"


def _duration(s: float) -> str:
    for unit, f in (("years", 3.15e7), ("days", 86400), ("h", 3600), ("min", 60)):
        if s >= f:
            return f"{s / f:.3g} {unit}"
    return f"{s:.3g} s"


@dataclass(frozen=True)
class Estimate:
    """Upper-bound estimate of one job: ``memory`` and ``disk`` in bytes, ``seconds`` of
    wall time on ``cores`` cores, ``run_steps`` = runs x control samples x substeps."""

    memory: float
    disk: float
    seconds: float
    run_steps: float
    switches_per_run: float


def estimate(problem, runs: int, record_every: int = 1, batch: int | None = None,
             in_flight: int = 1, store: bool = False, cores: int = 1) -> Estimate:
    """The estimate of ``runs`` runs of ``problem`` (a :class:`~mjftc.scenario.assemble.
    Problem`: nothing of its size is allocated yet), simulated ``batch`` at a time
    (``in_flight`` batches at once; default all at once), recorded every ``record_every``
    samples; ``store``: a campaign's store on disk (and its per-run metrics in memory)."""
    sc, sy = problem.scenario, problem.system
    n_state, n_fault, n_input = sy.n, sy.r, sy.m
    max_exit_rate = float(max(-sy.generator.Pi.diagonal().min(), 0.0))
    sim = sc.simulation
    horizon, rate, S = float(sim.horizon), float(sim.control_rate), float(sim.substeps)
    K = horizon * rate  # control samples (floats: no overflow whatever the input)
    nrec = K / max(record_every, 1) + 1
    batch = runs if batch is None else min(batch, runs)
    width = 2 * n_state + 2 * n_fault + n_input + 1  # x, xhat, g, ghat, u, mode
    switches = max_exit_rate * horizon + 1
    per_batch = batch * (nrec * width * 8 + switches * SWITCH_BYTES)
    tables = 4 * (2 * S * (K + 1) + 1) * max(n_fault, n_input) * 8
    memory = in_flight * per_batch + tables
    disk = 0.0
    if store:
        k = n_state // 2
        disk = runs * nrec * (k + 2) * 8 + runs * nrec + runs * 64 * 8
        memory += runs * 64 * 8  # the summary's per-run metrics
    run_steps = runs * K * S
    seconds = (run_steps * RUN_STEP_SECONDS + runs * switches * SWITCH_SECONDS) / max(cores, 1)
    return Estimate(memory, disk, seconds, run_steps, switches)


def check_budget(est: Estimate, problem, runs: int, disk_free: float | None = None,
                 time_limit: float | None = TIME_LIMIT) -> None:
    """ScenarioError naming the sizes that make ``est`` exceed the machine's available
    memory, the free disk (``disk_free``) or ``time_limit`` seconds."""
    sim = problem.scenario.simulation
    what = (f"simulation.horizon = {sim.horizon:g} s x control_rate = {sim.control_rate:g} Hz"
            f" x substeps = {sim.substeps} x {runs} run(s) = {est.run_steps:.3g} run-steps, "
            f"{est.switches_per_run:.3g} mode switches a run")
    fix = "; shorten the horizon, lower the rate or the substeps, or run fewer runs"
    mem = available_memory()
    if est.memory > MEMORY_FRACTION * mem:
        raise ScenarioError(f"{what}: needs about {_size(est.memory)} of memory, the machine "
                            f"has {_size(mem)} available (at most {MEMORY_FRACTION:.0%} of "
                            f"it is planned for){fix}")
    if disk_free is not None and est.disk > disk_free:
        raise ScenarioError(f"{what}: the store needs up to {_size(est.disk)} of disk, "
                            f"{_size(disk_free)} are free there{fix}")
    if time_limit is not None and est.seconds > time_limit:
        raise ScenarioError(f"{what}: would take about {_duration(est.seconds)} here (the "
                            f"limit is {_duration(time_limit)}){fix}")
