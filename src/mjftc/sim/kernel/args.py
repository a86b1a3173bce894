"""The closed-loop kernel's arguments, as one named object.

:class:`KernelArgs` is the kernel's signature written once: the generator
(:mod:`.codegen`) writes the compiled function's parameter list from its fields, in this
order, and the engine fills it by name (:func:`mjftc.sim.engine.simulate_problem`). Arrays
that vary per run have the run index last (lanes innermost).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

__all__ = ["KernelArgs", "ARG_NAMES"]


@dataclass(frozen=True)
class KernelArgs:
    """Everything one call of the compiled kernel reads and writes."""

    # plant (17), stacked per mode
    A: np.ndarray  # (N, n, n)
    B: np.ndarray  # (N, n, m)
    F: np.ndarray  # (N, n, r)
    C: np.ndarray  # (N, p, n)
    # observer (26), (28): z = [xhat; eta] discretised (estimation/adaptive.py)
    Phi: np.ndarray  # (N, n+r, n+r)
    Gu: np.ndarray  # (N, n+r, m)
    Ge: np.ndarray  # (N, n+r, p)
    K: np.ndarray  # (N, r, p), Lambda T_i
    zeta: float
    # controller: the law's index in the structure's laws, the second-order form (29),
    # the set-point and the law's per-axis values (len(kernel_names), k)
    law: int
    A21: np.ndarray  # (N, k, k)
    A22: np.ndarray  # (N, k, k)
    B2pinv: np.ndarray  # (N, m, k)
    F2: np.ndarray  # (N, k, r)
    xd: np.ndarray  # (k,)
    cvals: np.ndarray  # (len(kernel_names), k)
    # signals: compiled programs, channel slices, per-run parameters (P, R), and, when no
    # signal depends on a per-run parameter, their table on the half-step grid j Ts / (2 S):
    # tab_g (2 S (K + 1) + 1, r), tab_f (2 S (K + 1) + 1, m), and of their left limits
    # (tab_gl, tab_fl: what a step ending there sees; equal but at a break); brk: the times
    # in (0, horizon] where a signal's piece ends, sorted, then +inf
    code: np.ndarray
    consts: np.ndarray
    starts: np.ndarray
    cstarts: np.ndarray
    g0: int
    g1: int
    f0: int
    f1: int
    params: np.ndarray
    per_run_signals: bool
    tab_g: np.ndarray
    tab_f: np.ndarray
    tab_gl: np.ndarray
    tab_fl: np.ndarray
    brk: np.ndarray
    # mode paths, ragged: times/modes of run q are [path_off[q], path_off[q + 1])
    path_t: np.ndarray
    path_m: np.ndarray
    path_off: np.ndarray
    # initial conditions (n, R), (n, R), (r, R): eta_0 = ghat_0 (e_y(0) term added at k = 0)
    x0: np.ndarray
    xhat0: np.ndarray
    ghat0: np.ndarray
    # time grid
    Ts: float
    nsteps: int
    S: int
    rec_every: int
    bound: float
    # outputs, (nrec, R) and (nrec, dim, R); the engine hands out (R, nrec, dim) views
    o_mode: np.ndarray
    o_x: np.ndarray
    o_xhat: np.ndarray
    o_g: np.ndarray
    o_ghat: np.ndarray
    o_u: np.ndarray
    status: np.ndarray  # (R,) 0 ok, 1 diverged
    div_step: np.ndarray
    div_state: np.ndarray
    # kind of each matrix entry over the modes (int8): 0 zero in every mode, 1 the same
    # value in every mode, 2 varying (the generic branch of the forcing reads kB, kF)
    kA: np.ndarray
    kB: np.ndarray
    kF: np.ndarray
    kC: np.ndarray
    kK: np.ndarray
    kPhi: np.ndarray
    kGu: np.ndarray
    kGe: np.ndarray
    kA21: np.ndarray
    kA22: np.ndarray
    kF2: np.ndarray
    kB2: np.ndarray
    # flight runs (template.py's docstring): False for ideal sensors and the known mode (the
    # arrays below are then placeholders, never read); the believed mode's paths, ragged as
    # the true ones; the IMU on, the rows of y holding the angles and the body rates (3,),
    # the scales of n_k, m_k, a_k (model/sensors.py imu_scales) and the delay in samples;
    # the counter-based draws keyed by (seed, run index) (runs: (R,) int64); o_bel (nrec, R)
    # the believed mode at the record times
    flight: bool
    bpath_t: np.ndarray
    bpath_m: np.ndarray
    bpath_off: np.ndarray
    imu: bool
    imu_ang: np.ndarray
    imu_rate: np.ndarray
    sig_g: float
    walk: float
    sig_a: float
    dly: int
    seed: int
    runs: np.ndarray
    o_bel: np.ndarray

    def values(self) -> tuple:
        """The fields in signature order (what the compiled function is called with)."""
        return tuple(getattr(self, f) for f in ARG_NAMES)


#: the kernel's parameters, in order
ARG_NAMES: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(KernelArgs))


@dataclass(frozen=True)
class RotorKernelArgs:
    """Everything one call of the rotor vehicle's kernel (:mod:`.template_rotors`) reads and
    writes. The flight computer's matrices are indexed by the *believed* mode, the vehicle's
    effectiveness by the true one."""

    # the flight computer: the design model (13) (A, B, F only fill the lane copies the
    # linear kernel's loader writes), observer (26)/(28), controller (29), (34)-(35)
    A: np.ndarray  # (N, n, n)
    B: np.ndarray  # (N, n, m)
    F: np.ndarray  # (N, n, r)
    C: np.ndarray  # (N, p, n)
    Phi: np.ndarray  # (N, n+r, n+r)
    Gu: np.ndarray  # (N, n+r, m)
    Ge: np.ndarray  # (N, n+r, p)
    K: np.ndarray  # (N, r, p)
    zeta: float
    law: int
    A21: np.ndarray
    A22: np.ndarray
    B2pinv: np.ndarray
    F2: np.ndarray
    xd: np.ndarray
    cvals: np.ndarray
    # signals, as KernelArgs
    code: np.ndarray
    consts: np.ndarray
    starts: np.ndarray
    cstarts: np.ndarray
    g0: int
    g1: int
    f0: int
    f1: int
    params: np.ndarray
    per_run_signals: bool
    tab_g: np.ndarray
    tab_f: np.ndarray
    tab_gl: np.ndarray
    tab_fl: np.ndarray
    brk: np.ndarray
    # the chain's mode paths and the believed ones (mode_information), ragged as KernelArgs
    path_t: np.ndarray
    path_m: np.ndarray
    path_off: np.ndarray
    bpath_t: np.ndarray
    bpath_m: np.ndarray
    bpath_off: np.ndarray
    # the vehicle (model/plants/rotors.py): effectiveness per mode (N, 4), rotor positions
    # (4, 2) m, spins (4,), k_F, k_M, J (3,) kg m^2, tau_m s, speed limits rad/s, the healthy
    # allocator M^-1 (4, 4), hover thrust m g (N) and speed (rad/s)
    eff: np.ndarray
    pos: np.ndarray
    spins: np.ndarray
    kF: float
    kM: float
    J: np.ndarray
    tau_m: float
    w_min: float
    w_max: float
    Minv: np.ndarray
    thrust: float
    w_hover: float
    # the robustness study's switches (plant.motor_lag, .saturation, .rigid_body)
    lag: bool
    clip: bool
    nonlin: bool
    # sensors (model/sensors.py): imu on, the scales of n_k, m_k, a_k (imu_scales), the delay
    # in samples; the counter-based draws are keyed by (seed, run index) (runs: (R,) int64)
    imu: bool
    sig_g: float
    walk: float
    sig_a: float
    dly: int
    seed: int
    runs: np.ndarray
    # initial conditions (n, R), (n, R), (r, R)
    x0: np.ndarray
    xhat0: np.ndarray
    ghat0: np.ndarray
    Ts: float
    nsteps: int
    S: int
    rec_every: int
    bound: float
    # outputs: o_x has the plant state (n + 4: angles, rates, rotor speeds); o_bel the
    # believed mode, o_cmd the rotor speed commands, o_sat 1 where the allocator clipped
    o_mode: np.ndarray
    o_x: np.ndarray
    o_xhat: np.ndarray
    o_g: np.ndarray
    o_ghat: np.ndarray
    o_u: np.ndarray
    o_bel: np.ndarray
    o_cmd: np.ndarray
    o_sat: np.ndarray
    status: np.ndarray
    div_step: np.ndarray
    div_state: np.ndarray

    def values(self) -> tuple:
        return tuple(getattr(self, f) for f in ROTOR_ARG_NAMES)


#: the rotor kernel's parameters, in order
ROTOR_ARG_NAMES: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(RotorKernelArgs))
