"""Assembly: a validated :class:`~mjftc.scenario.Scenario` -> the numerical :class:`Problem`.

This is where the second stage of validation happens (generator, matrix shapes, expressions,
initial state sizes, gains), each failure a one-line :class:`~mjftc.errors.ScenarioError`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..control import CONTROLLERS, ControllerLaw
from ..errors import ScenarioError
from ..estimation.fafe import OBSERVERS
from ..estimation.gains import ObserverGains
from ..model.markov import Generator, ModePath, run_rng
from ..model.partial_rates import PartialGenerator, first_unknown, has_unknown
from ..model.plants import PLANTS
from ..model.signals import SignalSet, compile_signals
from ..model.system import MarkovJumpSystem, SecondOrderForm
from .design_cache import LMI_DESIGNS, cache_get, cache_put, design_cached, design_key
from .gains_file import load_gains
from .schema import Scenario

__all__ = ["Problem", "build_problem", "build_system", "build_system_partial"]


def build_system(sc: Scenario) -> MarkovJumpSystem:
    """The MarkovJumpSystem of a scenario (validates the generator and the plant section).

    A generator with ``"?"`` entries is refused here (one line naming the entry): what
    samples mode paths needs every rate; ``design`` and ``verify`` use
    :func:`build_system_partial`.
    """
    where = first_unknown(sc.markov.generator)
    if where is not None:
        PartialGenerator(sc.markov.generator)  # a row that cannot be a generator first
        i, j = where
        raise ScenarioError(
            f"markov.generator[{i}][{j}] = '?': this command samples mode paths and needs "
            "every rate; give a number there (only 'mjftc design' and 'mjftc verify' accept "
            "unknown rates: they hold for every admissible completion)")
    gen = Generator(sc.markov.generator, field="markov.generator")
    return PLANTS.get(sc.plant.kind).system(sc.plant, gen)


def build_system_partial(sc: Scenario) -> tuple[MarkovJumpSystem, PartialGenerator | None]:
    """The system and, when the generator has ``"?"`` entries, its :class:`PartialGenerator`
    (the system then carries the nominal completion, :meth:`PartialGenerator.nominal`)."""
    if not has_unknown(sc.markov.generator):
        return build_system(sc), None
    rates = PartialGenerator(sc.markov.generator)
    return PLANTS.get(sc.plant.kind).system(sc.plant, rates.nominal()), rates


@dataclass
class Problem:
    """Everything numerical a simulation needs, built once from a scenario."""

    scenario: Scenario
    system: MarkovJumpSystem
    signals: SignalSet
    gains: ObserverGains
    controller: ControllerLaw
    second_order: SecondOrderForm
    x0: np.ndarray
    xhat0: np.ndarray
    ghat0: np.ndarray
    initial_mode: int  # 0-based
    param_names: list[str] = field(default_factory=list)
    param_values: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def xd(self) -> np.ndarray:
        """The set-point of x1 (``reference.x1``)."""
        return self.controller.xd

    @property
    def Ts(self) -> float:
        return 1.0 / self.scenario.simulation.control_rate

    @property
    def nsteps(self) -> int:
        return int(round(self.scenario.simulation.horizon * self.scenario.simulation.control_rate))

    @property
    def horizon(self) -> float:
        return self.nsteps * self.Ts

    def draw_run(self, seed: int, run: int, rng: np.random.Generator | None = None):
        """Initial mode, x0, parameters and mode path of one run, from its own generator.

        Draw order (fixed, documented): initial mode, initial-state perturbation, parameters
        in ``[parameters]`` order, then the mode path. ``rng``: the run's generator in the
        state ``run_rng(seed, run)`` gives it, made already (a batch's
        :func:`~mjftc.model.markov.run_rngs`); None: made here.
        """
        rz = self.scenario.randomize
        rng = run_rng(seed, run) if rng is None else rng
        gen = self.system.generator
        if rz.initial_mode == "fixed":
            i0 = self.initial_mode
        else:
            # what rng.choice(n_modes, p=probs / probs.sum()) draws (one uniform, the first
            # mode whose normalised cumulative weight exceeds it: the same bits, tested),
            # with the table made once per problem instead of per run
            i0 = int(np.searchsorted(self._initial_cdf(), rng.random(), side="right"))
        x0 = self.x0.copy()
        if rz.x0_spread is not None:
            x0 = x0 + rng.uniform(-1.0, 1.0, size=x0.shape) * np.asarray(rz.x0_spread, float)
        prm = self.param_values.copy()
        for j, name in enumerate(self.param_names):
            d = rz.parameters.get(name)
            if d is None:
                continue
            if d.dist == "uniform":
                prm[j] = rng.uniform(d.low, d.high)
            elif d.dist == "normal":
                prm[j] = rng.normal(d.mean, d.std)
            else:
                prm[j] = float(rng.choice(np.asarray(d.values, float)))
        path = gen.sample_path(rng, i0, self.horizon)
        return i0, x0, prm, path

    def _initial_cdf(self) -> np.ndarray:
        """The cumulative distribution of a randomised initial mode, normalised as
        numpy's Generator.choice normalises its ``p`` (cumsum, divided by the last)."""
        rz, gen = self.scenario.randomize, self.system.generator
        key = (str(rz.initial_mode), gen.Pi.tobytes())
        memo = getattr(self, "_cdf_memo", None)
        if memo is None or memo[0] != key:
            probs = gen.stationary() if rz.initial_mode == "stationary" else np.asarray(
                rz.initial_mode, float)
            cdf = (probs / probs.sum()).cumsum()
            cdf /= cdf[-1]
            memo = self._cdf_memo = (key, cdf)
        return memo[1]

    @property
    def reference_only(self) -> str | None:
        """Why only the numpy reference loop (:func:`mjftc.sim.reference.reference_run`) can
        run this problem (a plant kind or a controller law without kernel code), or None
        when the compiled kernel can (every kernel runs ``[sensors]`` and
        ``[mode_information]``: run-time flags of one structure)."""
        sc = self.scenario
        plant = PLANTS.get(sc.plant.kind)
        if not plant.kernel:
            return f"plant kind '{sc.plant.kind}' has no kernel code"
        if not CONTROLLERS.get(sc.controller.law).kernel:
            return f"controller law '{sc.controller.law}' has no kernel code"
        return None

    @property
    def idealised(self) -> bool:
        """The paper's flight computer: ideal sensors without delay and the true mode at
        every sample. Otherwise a run records what the computer believed
        (:attr:`mjftc.sim.result.SimResult.plant`)."""
        sens = self.scenario.sensors
        return (sens.model == "ideal" and not sens.delay_samples
                and self.scenario.mode_information.kind == "known")

    @property
    def per_run_signals(self) -> bool:
        """True when some signal depends on a randomised parameter."""
        return bool(self.scenario.randomize.parameters) and self.signals.uses_params


def _vec(v, size, where, default=0.0):
    if v is None:
        return np.full(size, default, dtype=float)
    a = np.asarray(v, dtype=float)
    if a.shape != (size,):
        raise ScenarioError(f"{where}: {a.size} values, need {size}; give one per component")
    if not np.all(np.isfinite(a)):
        raise ScenarioError(f"{where}: entries must be finite")
    return a


def _gains(sc: Scenario, system: MarkovJumpSystem) -> ObserverGains:
    ob = sc.observer
    law = OBSERVERS.get(ob.law)
    zeta = law.run_zeta(ob)
    if ob.design == "file":
        g = load_gains(sc.resolve_path(ob.gains_file), system)
        return g if zeta == ob.zeta else g.with_zeta(zeta)
    if ob.design in LMI_DESIGNS:
        g = design_cached(sc, system)
        return g if zeta == ob.zeta else g.with_zeta(zeta)
    key = design_key(sc, "poles")
    g = cache_get(key, system)
    if g is None:
        from ..design.poles import place_observer
        from ..errors import DesignInfeasible

        poles = (ob.poles if ob.poles is not None else
                 law.design_poles(ob, system.n, system.r, 1.0 / sc.simulation.control_rate))
        try:
            g = place_observer(system, poles, ob.zeta, ob.Lambda)
        except DesignInfeasible as exc:
            raise ScenarioError(str(exc)) from None
        cache_put(key, g)
    return g.with_zeta(zeta)


def _check_whole_periods(sim) -> None:
    """The horizon must be a whole number of control periods (relative 1e-9): the flight
    computer samples at k Ts, and a horizon between two samples would be rounded silently."""
    samples = sim.horizon * sim.control_rate
    k = round(samples)
    if k < 1 or abs(samples - k) > 1e-9 * max(1.0, samples):
        lo = max(math.floor(samples), 1) / sim.control_rate
        hi = max(math.ceil(samples), 1) / sim.control_rate
        raise ScenarioError(
            f"simulation.horizon = {sim.horizon:g} s is not a whole number of control periods "
            f"at simulation.control_rate = {sim.control_rate:g} Hz ({samples:.6g} samples); "
            f"use horizon = {lo:.10g}" + (f" or {hi:.10g}" if hi != lo else "")
            + " s, or a rate that divides it")


def build_problem(sc: Scenario, gains: ObserverGains | None = None) -> Problem:
    """Validate and assemble. ``gains`` overrides the scenario's observer design."""
    _check_whole_periods(sc.simulation)
    system = build_system(sc)
    N, n, m, r = system.n_modes, system.n, system.m, system.r
    if sc.sensors.model == "imu" and PLANTS.get(sc.plant.kind).imu_channels(sc.plant) is None:
        raise ScenarioError(f"sensors.model = 'imu': plant kind '{sc.plant.kind}' does not "
                            "measure attitude angles and body rates; use model = 'ideal', or "
                            "kind 'quadrotor' (measure = 'angles_and_rates') or "
                            "'quadrotor-rotors'")
    if not 1 <= sc.markov.initial_mode <= N:
        raise ScenarioError(f"markov.initial_mode: {sc.markov.initial_mode} is out of range; "
                            f"modes are numbered 1..{N}")
    rz = sc.randomize
    if isinstance(rz.initial_mode, list):
        pr = np.asarray(rz.initial_mode, float)
        if pr.shape != (N,) or np.any(pr < 0) or not np.isclose(pr.sum(), 1.0):
            raise ScenarioError(f"randomize.initial_mode: {rz.initial_mode} must be {N} "
                                "probabilities >= 0 summing to 1, 'fixed' or 'stationary'")
    names = list(sc.parameters)
    for name in rz.parameters:
        if name not in sc.parameters:
            raise ScenarioError(f"randomize.parameters.{name}: not declared in [parameters]; "
                                f"add '{name} = <nominal value>' there")
    channels = {"g": sc.channels.get("g", ["0"] * r), "f": sc.channels.get("f", ["0"] * m)}
    if len(channels["g"]) != r:
        raise ScenarioError(f"channels.g: {len(channels['g'])} components, but F has r = {r} "
                            "columns; give one expression per fault channel")
    if len(channels["f"]) != m:
        raise ScenarioError(f"channels.f: {len(channels['f'])} components, but B has m = {m} "
                            "columns; give one expression per input")
    signals = compile_signals(dict(sc.signals), channels, names)
    x0 = _vec(sc.initial.x, n, "initial.x")
    xhat0 = _vec(sc.initial.xhat, n, "initial.xhat")
    ghat0 = _vec(sc.initial.ghat, r, "initial.ghat")
    if rz.x0_spread is not None:
        _vec(rz.x0_spread, n, "randomize.x0_spread")
    so = system.second_order()
    xd = _vec(sc.reference.x1, so.k, "reference.x1")
    ctrl = CONTROLLERS.get(sc.controller.law)(sc.controller, so, xd)
    ctrl.kernel_values()  # validates per-axis gains (one per axis or one number)
    if gains is None:
        gains = _gains(sc, system)
    else:
        gains.check_fits(system)
    return Problem(sc, system, signals, gains, ctrl, so, x0, xhat0, ghat0,
                   sc.markov.initial_mode - 1, names,
                   np.array([sc.parameters[k] for k in names], dtype=float))


def mode_path_arrays(paths: list[ModePath]):
    """Ragged arrays (times, modes, offsets) of a list of paths, for the kernel."""
    off = np.zeros(len(paths) + 1, dtype=np.int64)
    off[1:] = np.cumsum([len(p.times) for p in paths])
    t = np.concatenate([p.times for p in paths]) if paths else np.zeros(0)
    md = np.concatenate([p.modes for p in paths]).astype(np.int64) if paths else np.zeros(0, int)
    return t, md, off
