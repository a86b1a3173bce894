"""The closed loop in plain numpy, one run: the oracle the compiled kernel is tested against.

The flight computer is :class:`mjftc.FlightComputer` (the components' numpy ``step``s); the
plant's right-hand side is the plant kind's numpy ``rhs``, integrated as the kernel does it,
written out independently:

- one control interval [t_k, t_k + Ts] is cut into segments at the mode switches and the
  signal breaks inside it (a switch exactly at t_{k+1} holds from t_{k+1});
- each segment [a, b] takes ``S`` classic RK4 steps of h = (b - a) / S, the forcing
  B_i (u + f(t)) + F_i g(t) evaluated at the stage times, each step's end at the signals'
  left limit and the last one exactly at b;
- the measurement at t_k is y_k = C_i x(t_k), i the mode at t_k.

The plant kind brings the plant as the loop runs it (:meth:`~mjftc.model.plants.base.Plant.
loop`): its initial state (which may have more states than the design model the computer
holds, the rotor speeds of ``quadrotor-rotors``), its numpy right-hand side, the measurement
the computer would see from ideal sensors, and how the computer's u reaches it (a linear
plant takes u and adds f(t) at each stage; the rotor vehicle's allocator turns u + f_bar into
rotor speed commands held over the interval). What the computer sees of that measurement is
``[sensors]``' (:mod:`mjftc.model.sensors`), and the mode it is told ``[mode_information]``'s
(:mod:`mjftc.model.mode_information`); with the defaults (ideal, known) the loop is the
kernel's.

It is slow (a Python loop over samples) and meant for tests and for reading.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass

import numpy as np

from ..model.markov import ModePath

__all__ = ["ReferenceRun", "reference_run"]


@dataclass
class ReferenceRun:
    """One run's samples: ``t`` (K+1,), ``mode`` (K+1,) 0-based, ``x``/``xhat`` (K+1, n),
    ``g``/``ghat`` (K+1, r), ``u`` (K+1, m): the kernel's record layout for one run.

    Beyond it: ``believed`` (K+1,), the mode the computer was told (0-based); ``x`` is the
    *plant* state (its columns ``state_names``, n_p >= n); ``command`` (K+1, c), what reached
    the actuators (u itself for a linear plant; rotor speed commands, rad/s, for
    ``quadrotor-rotors``), columns ``command_names``; ``saturated`` (K+1,) bool, whether the
    allocator clipped a command at that sample.
    """

    t: np.ndarray
    mode: np.ndarray
    x: np.ndarray
    xhat: np.ndarray
    g: np.ndarray
    ghat: np.ndarray
    u: np.ndarray
    believed: np.ndarray | None = None
    command: np.ndarray | None = None
    saturated: np.ndarray | None = None
    state_names: tuple[str, ...] = ()
    command_names: tuple[str, ...] = ()
    #: the control step after which the run left the bound (-1: it did not), and the index
    #: of the first offending state (n + j: the observer's eta_j), as the kernel reports them
    div_step: int = -1
    div_state: int = -1
    #: the mode path the run followed (its own draw, or the one it was given)
    path: ModePath | None = None


def _cuts(t0: float, t1: float, path: ModePath, breaks: np.ndarray) -> list[float]:
    inner = [s for s in path.times[1:] if t0 < s < t1] + [b for b in breaks if t0 < b < t1]
    return [t0, *sorted(set(inner)), t1]


def _rk4(x, a, b, S, rhs):
    """S classic RK4 steps over [a, b]; ``rhs(t, x, end)``, ``end`` for a step's end."""
    h = (b - a) / S
    for st in range(S):
        ts = a + st * h
        te = b if st == S - 1 else min(a + (st + 1) * h, b)
        k1 = rhs(ts, x, False)
        k2 = rhs(ts + 0.5 * h, x + 0.5 * h * k1, False)
        k3 = rhs(ts + 0.5 * h, x + 0.5 * h * k2, False)
        k4 = rhs(te, x + h * k3, True)
        x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


class _SignalsAt:
    """f(t) and g(t) (right values, or left limits at a step's end) of one run.

    The times the regular intervals need (every RK4 stage time of an interval with no
    switch or break inside, formed as :func:`_rk4` forms them, elementwise) are evaluated
    in one vectorised call per channel and kept by exact time; other times (segments cut
    at a switch) are evaluated when asked. Same values as evaluating each time alone: the
    same program runs on the same float."""

    def __init__(self, sig, prm, K: int, Ts: float, S: int):
        self.sig, self.prm = sig, prm
        a = np.arange(K) * Ts
        b = np.arange(1, K + 1) * Ts
        h = (b - a) / S
        starts, mids, ends = [], [], []
        for st in range(S):
            ts = a + st * h
            starts.append(ts)
            mids.append(ts + 0.5 * h)
            ends.append(b if st == S - 1 else np.minimum(a + (st + 1) * h, b))
        # and the flight computer's Simpson average of f over each interval (flight.py)
        k = np.arange(K + 1) * Ts
        right = np.unique(np.concatenate([*starts, *mids, k, k + 0.5 * Ts]))
        left = np.unique(np.concatenate([*ends, k + Ts]))
        self.memo = {}
        for tt, lf in ((right, False), (left, True)):
            fv = sig.evaluate("f", tt, prm, left=lf)
            gv = sig.evaluate("g", tt, prm, left=lf)
            keys = zip(tt.tolist(), [lf] * tt.size, strict=True)
            self.memo.update(zip(keys, zip(fv, gv, strict=True), strict=True))

    def __call__(self, t: float, left: bool):
        hit = self.memo.get((t, left))
        if hit is None:
            hit = (self.sig.evaluate("f", [t], self.prm, left=left)[0],
                   self.sig.evaluate("g", [t], self.prm, left=left)[0])
        return hit


def _mode_at(times: list, modes: list, t: float) -> int:
    """ModePath.mode_at for one time (right-continuous), on lists."""
    return modes[max(bisect.bisect_right(times, t) - 1, 0)]


def reference_run(problem, seed: int, run: int = 0, path: ModePath | None = None) -> ReferenceRun:
    """Simulate run ``run`` of ``problem`` (its draws from ``run_rng(seed, run)``, the
    sensors' from ``sensor_rng(seed, run)``; ``path`` overrides the mode path) with the numpy
    flight computer and the plant kind's numpy plant."""
    from ..flight import FlightComputer
    from ..model.mode_information import believed_path
    from ..model.plants import PLANTS
    from ..model.sensors import SensorStream

    _, x0, prm, drawn = problem.draw_run(seed, run)
    path = drawn if path is None else path
    sc = problem.scenario
    belief = believed_path(path, sc.mode_information)
    sysm, sig = problem.system, problem.signals
    plant = PLANTS.get(sc.plant.kind).loop(problem)
    S, Ts, K = int(sc.simulation.substeps), problem.Ts, problem.nsteps
    fg = _SignalsAt(sig, prm, K, Ts, S)
    fc = FlightComputer.from_problem(problem, params=prm, f_at=lambda t, left: fg(t, left)[0])
    sensors = SensorStream(sc.sensors, plant.imu_channels, seed, run, Ts, K)
    breaks = sig.breaks()
    x = plant.initial_state(x0)
    n, m, r = sysm.n, sysm.m, sysm.r
    nc = len(plant.command_names)
    out = ReferenceRun(np.arange(K + 1) * Ts, np.zeros(K + 1, int), np.zeros((K + 1, x.size)),
                       np.zeros((K + 1, n)), np.zeros((K + 1, r)), np.zeros((K + 1, r)),
                       np.zeros((K + 1, m)), np.zeros(K + 1, int), np.zeros((K + 1, nc)),
                       np.zeros(K + 1, bool), tuple(plant.state_names),
                       tuple(plant.command_names), path=path)
    ptimes, pmodes = [float(v) for v in path.times], [int(v) for v in path.modes]
    btimes, bmodes = [float(v) for v in belief.times], [int(v) for v in belief.modes]
    bound = sc.simulation.divergence_bound
    for k in range(K + 1):
        t = k * Ts
        i = _mode_at(ptimes, pmodes, t)
        b = _mode_at(btimes, bmodes, t)
        y = plant.measure(i, x)
        u = fc.step(t, y if sensors.ideal else sensors.seen(k, y), b + 1)
        cmd, sat = plant.actuate(u, fc.known_input(t) if plant.uses_known_input else None)
        if hasattr(plant, "hold"):  # e.g. rotor speeds that follow their command at once
            x = plant.hold(x, cmd)
        out.mode[k], out.x[k], out.xhat[k], out.ghat[k], out.u[k] = i, x, fc.xhat, fc.ghat, u
        out.believed[k], out.command[k], out.saturated[k] = b, cmd, sat
        out.g[k] = fg(t, False)[1]
        if k == K:
            break
        cuts = _cuts(t, (k + 1) * Ts, path, breaks)
        for a, b_ in zip(cuts[:-1], cuts[1:], strict=True):
            j = _mode_at(ptimes, pmodes, a)

            def rhs(ts, z, end, j=j, cmd=cmd):
                f, g = fg(ts, end)
                return plant.rhs(j, z, cmd, f, g)

            x = _rk4(x, a, b_, S, rhs)
        bad = _out_of_bound(x, fc.observer, bound)
        if bad >= 0:
            # the kernel's rule: non-finite or beyond the bound after the step stops the run;
            # the samples from k + 1 on are left as recorded so far (zeros; SimResult: NaN)
            out.div_step, out.div_state = k + 1, bad
            break
    return out


def _out_of_bound(x, observer, bound: float) -> int:
    """Index of the first state of (x, xhat) or of the observer's eta (n + j) that is not
    finite or beyond ``bound`` (the kernel's order, for a plant state of the design's size;
    a larger plant state's extra entries, rotor speeds, are checked after xhat), -1 if
    none."""
    xh, n = observer.xhat, observer.xhat.size
    for i in range(n):
        if not (abs(x[i]) <= bound and abs(xh[i]) <= bound):
            return i
    for j in range(observer.eta.size):
        if not abs(observer.eta[j]) <= bound:
            return n + j
    for i in range(n, x.size):
        if not abs(x[i]) <= bound:
            return i + observer.eta.size
    return -1
