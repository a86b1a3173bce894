"""The compiled kernel of the rotor vehicle (``kind = "quadrotor-rotors"``): its arguments
from a problem, its record as a :class:`~.result.SimResult` (the same layout as the numpy
loop's, :func:`mjftc.sim.engine._served`). Called by :func:`mjftc.sim.engine.simulate_problem`
for a plant kind with its own template (:mod:`.kernel.template_rotors`)."""

from __future__ import annotations

import numpy as np

from ..model.mode_information import believed_path
from ..model.sensors import imu_scales
from ..scenario.assemble import mode_path_arrays
from .kernel.args import RotorKernelArgs
from .result import SimResult

__all__ = ["simulate_rotors"]


def simulate_rotors(problem, st, kernel, seed: int, idx: np.ndarray, record_every: int,
                    paths) -> SimResult:
    """Runs ``idx`` of ``problem`` on the compiled rotor kernel ``kernel`` (structure
    ``st``)."""
    from ..model.plants.rotors import ROTOR_NAMES, RotorLoop, build_vehicle
    from .engine import _buffer, _draws, _observer, _signal_tables

    sc = problem.scenario
    sysm, g, so, s = problem.system, problem.gains, problem.second_order, problem.signals
    n, m, r = sysm.n, sysm.m, sysm.r
    R = len(idx)
    x0, prm, drawn = _draws(problem, seed, idx, paths)
    pt, pm, poff = mode_path_arrays(drawn)
    bt, bm, boff = mode_path_arrays([believed_path(pa, sc.mode_information) for pa in drawn])
    Ts, K = problem.Ts, problem.nsteps
    Phi, Gu, Ge, Kg = _observer(problem)
    veh = build_vehicle(sc.plant, sysm.n_modes)
    nrec = K // record_every + 1
    NP = n + 4
    o = {nm: _buffer("rotor_" + nm, shape, dt) for nm, shape, dt in (
        ("mode", (nrec, R), np.int64), ("x", (nrec, NP, R), np.float64),
        ("xhat", (nrec, n, R), np.float64), ("g", (nrec, r, R), np.float64),
        ("ghat", (nrec, r, R), np.float64), ("u", (nrec, m, R), np.float64),
        ("bel", (nrec, R), np.int64), ("cmd", (nrec, 4, R), np.float64),
        ("sat", (nrec, R), np.int8))}
    status, dstep, dstate = (np.empty(R, np.int64) for _ in range(3))
    breaks = s.breaks()
    tab_g, tab_f, tab_gl, tab_fl = _signal_tables(
        problem, prm[:, 0] if R else np.zeros(prm.shape[0]))
    sens = sc.sensors
    sig_g, walk, sig_a = imu_scales(sens, Ts)
    ctrl = problem.controller
    kernel(*RotorKernelArgs(
        A=sysm.A, B=sysm.B, F=sysm.F, C=sysm.C, Phi=Phi, Gu=Gu, Ge=Ge, K=Kg, zeta=float(g.zeta),
        law=st.laws.index(ctrl.name), A21=so.A21, A22=so.A22, B2pinv=so.B2pinv, F2=so.F2,
        xd=ctrl.xd, cvals=np.ascontiguousarray(ctrl.kernel_values()),
        code=s.code, consts=s.consts, starts=s.starts, cstarts=s.cstarts,
        g0=s.channels["g"].start, g1=s.channels["g"].stop, f0=s.channels["f"].start,
        f1=s.channels["f"].stop, params=prm, per_run_signals=problem.per_run_signals,
        tab_g=tab_g, tab_f=tab_f, tab_gl=tab_gl, tab_fl=tab_fl,
        brk=np.append(breaks[breaks > 0], np.inf), path_t=pt, path_m=pm, path_off=poff,
        bpath_t=bt, bpath_m=bm, bpath_off=boff,
        eff=np.ascontiguousarray(veh.eff), pos=np.ascontiguousarray(veh.positions),
        spins=np.ascontiguousarray(veh.spins), kF=float(veh.kF), kM=float(veh.kM),
        J=np.ascontiguousarray(veh.J), tau_m=float(veh.tau_m), w_min=float(veh.w_min),
        w_max=float(veh.w_max), Minv=np.ascontiguousarray(veh.allocator.Minv),
        thrust=float(veh.hover_thrust), w_hover=float(veh.hover_speed),
        lag=bool(sc.plant.motor_lag), clip=bool(sc.plant.saturation),
        nonlin=sc.plant.rigid_body == "nonlinear",
        imu=sens.model == "imu", sig_g=float(sig_g), walk=float(walk), sig_a=float(sig_a),
        dly=int(sens.delay_samples), seed=int(seed), runs=np.ascontiguousarray(idx, np.int64),
        x0=np.ascontiguousarray(x0), xhat0=np.repeat(problem.xhat0[:, None], R, axis=1),
        ghat0=np.repeat(problem.ghat0[:, None], R, axis=1),
        Ts=Ts, nsteps=K, S=int(sc.simulation.substeps), rec_every=int(record_every),
        bound=float(sc.simulation.divergence_bound),
        o_mode=o["mode"], o_x=o["x"], o_xhat=o["xhat"], o_g=o["g"], o_ghat=o["ghat"],
        o_u=o["u"], o_bel=o["bel"], o_cmd=o["cmd"], o_sat=o["sat"], status=status,
        div_step=dstep, div_state=dstate).values())
    xall = o["x"].transpose(2, 0, 1)
    plant = {"x": np.ascontiguousarray(xall[:, :, n:]), "x_names": ROTOR_NAMES,
             "command": np.ascontiguousarray(o["cmd"].transpose(2, 0, 1)),
             "command_names": RotorLoop.command_names,
             "believed": np.ascontiguousarray(o["bel"].T),
             "saturated": o["sat"].T.astype(bool)}
    return SimResult(
        problem=problem, seed=int(seed), runs=idx, t=np.arange(nrec) * record_every * Ts,
        mode=o["mode"].T, x=np.ascontiguousarray(xall[:, :, :n]),
        xhat=o["xhat"].transpose(2, 0, 1), g=o["g"].transpose(2, 0, 1),
        ghat=o["ghat"].transpose(2, 0, 1), u=o["u"].transpose(2, 0, 1),
        diverged=status.astype(bool), div_step=dstep, div_state=dstate, paths=drawn,
        record_every=int(record_every), plant=plant)
