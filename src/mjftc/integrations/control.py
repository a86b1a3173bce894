"""python-control bridge: plants in, the flight computer out (``pip install 'mjftc[control]'``).

* :func:`scenario_from_control`: a ``kind = "matrices"`` scenario from per-mode
  continuous-time ``control.StateSpace`` plants (x' = A_i x + B_i u, y = C_i x, D_i = 0), the
  mode generator and the fault-channel matrix F.
* :func:`flight_computer_iosys`: a :class:`~mjftc.flight.FlightComputer` as a discrete-time
  ``control.NonlinearIOSystem`` (dt = Ts) whose own simulation reproduces ``fc.step``.

The flight computer as a system. Inputs ``y[0]..y[p-1]`` (the measured outputs, the rows of
C) and ``mode`` (a float holding the mode 1..N the computer believes; rounded to the nearest
integer, so a signal interpolated between samples still names a mode). Outputs: the m inputs
u, named as the plant's inputs when the scenario names them (``plant.inputs``), else
``u[0]..u[m-1]`` (python-control's default input names of the plant, so that
``control.interconnect`` connects the loop by name). State (n + r + 1 values):
``[xhat; eta; first]``, the observer state z = [xhat; eta] of
:class:`~mjftc.estimation.fafe.FAFEObserver` (eta the integrated state of the FAFE law (28))
and a flag that is 1.0 before the first sample and 0.0 after it. With the flag set, the
output and update functions pick eta_0 = ghat_0 - zeta Lambda T_i e_y(0) at the sample so
that ghat_0 is the given initial estimate, as ``FAFEObserver.correct`` does on its first
call; the initial state is therefore ``[xhat_0; ghat_0; 1.0]``
(:func:`flight_computer_x0`).

At the sample t_k python-control evaluates the output function and then the update function,
both from the same state z_k and input (y_k, mode_k). Both compute the estimates
(xhat_k, ghat_k) and u_k by the controller exactly as ``fc.step`` does; the update returns
z_{k+1} (``FAFEObserver.predict`` with u_k + f_k held, f_k = ``fc.known_input(t_k)``) and the
flag 0.0. The functions do not touch ``fc``'s own observer: the system and ``fc.step`` can be
used side by side.
"""

from __future__ import annotations

import re

import numpy as np

from ..errors import ScenarioError, UsageError
from ..estimation.fafe import fafe_correct, fafe_predict

__all__ = ["scenario_from_control", "flight_computer_iosys", "flight_computer_x0"]

_MISSING = ("python-control is not installed; mjftc.integrations.control needs it: "
            "pip install 'mjftc[control]'")


def _control():
    """The python-control module, or a one-line UsageError naming the install command."""
    try:
        import control
    except ImportError:
        raise UsageError(_MISSING) from None
    return control


# --------------------------------------------------------------------------- numpy helpers
def flight_computer_x0(fc, xhat0=None, ghat0=None) -> np.ndarray:
    """The initial state [xhat_0; ghat_0; 1.0] of :func:`flight_computer_iosys` (default:
    the scenario's ``initial.xhat`` and ``initial.ghat``, as ``fc.reset()``)."""
    pb, n, r = fc.problem, fc.system.n, fc.system.r
    xh = np.asarray(pb.xhat0 if xhat0 is None else xhat0, float)
    gh = np.asarray(pb.ghat0 if ghat0 is None else ghat0, float)
    if xh.shape != (n,):
        raise UsageError(f"xhat0: {xh.size} values of shape {xh.shape}; give n = {n}")
    if gh.shape != (r,):
        raise UsageError(f"ghat0: {gh.size} values of shape {gh.shape}; give r = {r}")
    return np.concatenate([xh, gh, [1.0]])


def _default_labels(labels, stem: str) -> bool:
    return all(re.fullmatch(rf"{stem}\[{j}\]", s) for j, s in enumerate(labels))


def _output_names(system) -> list[str]:
    names = list(system.input_names)
    if names == [f"u{j + 1}" for j in range(system.m)]:  # unnamed: python-control's default
        return [f"u[{j}]" for j in range(system.m)]
    return names


def _mode_index(v: float, N: int, t: float) -> int:
    if not np.isfinite(v) or not 1 <= round(float(v)) <= N:
        raise UsageError(f"input 'mode' = {float(v)!r} at t = {t:g} s: must hold a mode 1..{N} "
                         "(modes are numbered from 1)")
    return int(round(float(v))) - 1


# --------------------------------------------------------------------------- the flight computer
def flight_computer_iosys(fc, name: str = "flight_computer"):
    """``fc`` (a :class:`~mjftc.flight.FlightComputer`) as a discrete-time
    ``control.NonlinearIOSystem`` with dt = ``fc.Ts`` (module docstring: signals, state,
    first sample). Start it from :func:`flight_computer_x0`.

    Raises
    ------
    UsageError
        python-control missing, or an observer law this bridge does not know.
    """
    ct = _control()
    from ..estimation.fafe import FAFEObserver

    obs = fc.observer
    if not isinstance(obs, FAFEObserver):
        raise UsageError(f"observer law {type(obs).__name__}: flight_computer_iosys knows the "
                         "FAFE observer state [xhat; eta] only; use observer.law = 'fafe' or "
                         "'conventional'")
    sysm = fc.system
    N, n, p, r = sysm.n_modes, sysm.n, sysm.p, sysm.r
    C, K, zeta = sysm.C, obs.K, obs.zeta
    Phi, Gu, Ge = obs.Phi, obs.Gu, obs.Ge
    ctrl, known = fc.controller, fc.known_input

    def cycle(t, z, v):
        z, v = np.asarray(z, float), np.asarray(v, float)
        i = _mode_index(v[p], N, t)
        xhat = z[:n]
        ghat, eta, ey = fafe_correct(C[i], K[i], zeta, xhat, z[n:n + r], z[n + r] != 0.0,
                                     v[:p])
        f = known(float(t))
        u = ctrl.step(xhat, ghat, i, f)
        return i, xhat, eta, ey, u, f

    def output(t, z, v, params):
        return cycle(t, z, v)[4]

    def update(t, z, v, params):
        i, xhat, eta, ey, u, f = cycle(t, z, v)
        xn, en = fafe_predict(Phi[i], Gu[i], Ge[i], xhat, eta, u + f, ey)
        return np.concatenate([xn, en, [0.0]])

    states = ([f"xhat[{s}]" for s in sysm.state_names] + [f"eta[{j}]" for j in range(r)]
              + ["first"])
    return ct.NonlinearIOSystem(
        update, output, inputs=[f"y[{a}]" for a in range(p)] + ["mode"],
        outputs=_output_names(sysm), states=states, dt=fc.Ts, name=name)


# --------------------------------------------------------------------------- plants in
def _labels(systems, attr: str, stem: str, what: str):
    """The names of mode 1's states/inputs unless python-control's defaults; every other
    mode must have the same names or the defaults."""
    first = list(getattr(systems[0], attr))
    for i, s in enumerate(systems[1:], start=2):
        lab = list(getattr(s, attr))
        if lab != first and not _default_labels(lab, stem):
            raise ScenarioError(f"mode {i}: {what} names {lab} differ from mode 1's {first}; "
                                "name them the same in every mode (or only in mode 1)")
    return None if _default_labels(first, stem) else first


def _fault_matrix(F, N: int, n: int):
    try:
        a = np.asarray(F, dtype=float)
    except (TypeError, ValueError):
        raise ScenarioError("F: not a numeric matrix; give one n x r matrix for all modes or "
                            f"a list of {N} (one per mode)") from None
    if a.ndim == 2:
        a = a[None]
    if a.ndim != 3 or a.shape[0] not in (1, N):
        raise ScenarioError(f"F: shape {np.shape(F)}; give one n x r matrix for all modes or "
                            f"a list of {N} n x r matrices (one per mode)")
    if a.shape[1] != n:
        raise ScenarioError(f"F: {a.shape[1]} rows, but the plant has n = {n} states; give "
                            "F with one row per state")
    return a


def _checked_systems(ct, systems, N: int) -> list:
    """The per-mode StateSpace list, or ScenarioError naming the mode and the problem."""
    if isinstance(systems, (list, tuple)):
        systems = list(systems)
        if len(systems) != N:
            raise ScenarioError(f"systems: {len(systems)} StateSpace systems for the "
                                f"generator's {N} modes; give one per mode or a single one "
                                "for all modes")
    elif isinstance(systems, ct.StateSpace):
        systems = [systems]
    else:
        raise ScenarioError(f"systems: a {type(systems).__name__}; give a control.StateSpace "
                            "or a list of them, one per mode")
    if not systems:
        raise ScenarioError("systems: an empty list; give one control.StateSpace per mode")
    for i, s in enumerate(systems, start=1):
        if not isinstance(s, ct.StateSpace):
            hint = (" (convert it with control.ss(sys))"
                    if isinstance(s, ct.TransferFunction) else "")
            raise ScenarioError(f"mode {i}: a {type(s).__name__}, not a control.StateSpace"
                                + hint)
        if s.dt != 0:
            raise ScenarioError(f"mode {i}: dt = {s.dt!r}, a discrete-time system; give the "
                                "continuous-time plant (dt = 0): mjftc samples it at "
                                "simulation.control_rate itself")
        if np.any(np.asarray(s.D) != 0):
            raise ScenarioError(f"mode {i}: D must be zero (the plant model has no "
                                "feedthrough)")
    return systems


def scenario_from_control(systems, generator, F, **sections):
    """A ``kind = "matrices"`` scenario from python-control plants.

    Parameters
    ----------
    systems : control.StateSpace or list of them
        Continuous-time (dt = 0) plants x' = A_i x + B_i u, y = C_i x with D_i = 0, one per
        mode, or one for all modes. Non-default state and input names
        (``state_labels``, ``input_labels``) become ``plant.states`` / ``plant.inputs``.
    generator : (N, N) array
        Mode transition rates, row i = from mode i, rows summing to 0.
    F : (n, r) array or list of N of them
        Fault/disturbance channels (the plant model's F_i g(t)).
    **sections
        Further scenario sections as dicts (``controller={...}``, ``simulation={...}``,
        ``initial={...}``, ``channels={...}``, ...) or values (``name="..."``).
        ``plant={...}`` and ``markov={...}`` add keys (e.g. ``units``, ``initial_mode``) to
        the sections built here; ``initial.x`` defaults to zeros.

    Raises
    ------
    ScenarioError
        One line naming the mode and the problem (feedthrough, discrete time, sizes, types),
        or the scenario schema's own message.
    """
    ct = _control()
    from ..model.markov import Generator
    from ..scenario.assemble import build_system
    from ..scenario.schema import scenario_from_dict

    N = Generator(generator, field="generator").n_modes
    systems = _checked_systems(ct, systems, N)
    n, m, p = systems[0].nstates, systems[0].ninputs, systems[0].noutputs
    for i, s in enumerate(systems[1:], start=2):
        if (s.nstates, s.ninputs, s.noutputs) != (n, m, p):
            raise ScenarioError(f"mode {i}: {s.nstates} states, {s.ninputs} inputs, "
                                f"{s.noutputs} outputs, but mode 1 has {n}, {m}, {p}; every "
                                "mode needs the same sizes")
    Fa = _fault_matrix(F, N, n)

    def mats(attr):
        ms = [np.asarray(getattr(s, attr), float).tolist() for s in systems]
        return ms[0] if len(ms) == 1 else ms

    plant = {"kind": "matrices", "A": mats("A"), "B": mats("B"), "C": mats("C"),
             "F": Fa[0].tolist() if Fa.shape[0] == 1 else Fa.tolist()}
    states = _labels(systems, "state_labels", "x", "state")
    inputs = _labels(systems, "input_labels", "u", "input")
    if states:
        plant["states"] = states
    if inputs:
        plant["inputs"] = inputs
    data = {"name": "python-control", "plant": plant,
            "markov": {"generator": np.asarray(generator, float).tolist()},
            "initial": {"x": [0.0] * n}}
    for key, val in sections.items():
        if key in ("plant", "markov", "initial") and isinstance(val, dict):
            mine = {"plant": ("kind", "A", "B", "C", "F"), "markov": ("generator",)}.get(key, ())
            for k in val:
                if k in mine:
                    raise ScenarioError(f"{key}.{k}: given by the arguments of "
                                        f"scenario_from_control; drop it from {key}=")
            data[key] = {**data[key], **val}
        else:
            data[key] = val
    sc = scenario_from_dict(data, "scenario_from_control")
    build_system(sc)  # the generator and the matrices (no file I/O, no design)
    return sc
