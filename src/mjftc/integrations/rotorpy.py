"""RotorPy as an independent plant: our flight computer on RotorPy's ``Multirotor``
(``pip install -e '.[rotorpy]'``; RotorPy 3.0.0, docs/ROTORS_ROTORPY.md).

The loop, one control sample t_k at a time (Ts = 1 / control_rate):

1. RotorPy's state -> our measurement: the attitude quaternion (RotorPy's order [i, j, k, w],
   body to world, scipy's convention) to ZYX Euler angles (phi, theta, psi) of eqs. (1)-(3)
   (:func:`euler_from_quat`), RotorPy's ``w`` (body axes) as our body rates [p, q, r];
   y = C_i [angles; rates] (``RotorLoop.measure``), then ``[sensors]`` (ideal or imu, delay:
   :class:`~mjftc.model.sensors.SensorStream`, the sensors' own generator per run);
2. the flight computer (:class:`~mjftc.FlightComputer`) gets y and the mode it is told
   (``[mode_information]``: known, delayed or unknown, :func:`~mjftc.model.mode_information.
   believed_path`) and returns the torque u;
3. our allocator (the healthy vehicle's M^-1, :mod:`mjftc.model.plants.allocation`) turns the
   thrust of an altitude hold and u + f_bar into rotor speed commands, renumbered into
   RotorPy's rotor order and passed as ``cmd_motor_speeds``, held over the interval;
4. RotorPy integrates its own equations (``Multirotor.step``: ``solve_ivp``, RK45 with its
   default tolerances, motor lag, rotor speed limits, its aerodynamics) over the interval,
   cut at the mode switches and signal breaks, in :class:`FaultyMultirotor`, which scales
   each rotor's thrust and reaction torque by its effectiveness in the true mode and adds
   the scenario's torque channel g(t).

The mode path is the scenario's chain drawn by ``Problem.draw_run(seed, run)`` (the engine's
``run_rng(seed, run)``), so a run here and ``mjftc simulate`` of the same scenario and seed
follow the same mode path and sensor noise.

Altitude hold (so that the attitude test is not a free fall): T = m (g + a) / (cos phi
cos theta), a = k_p (z_0 - z) - k_d v_z clipped to +-0.05 g, k_p = 4 1/s^2, k_d = 4 1/s
(critically damped at 2 rad/s), the cosine floored at 0.5, from RotorPy's true altitude and
climb rate (not from the flight computer, which estimates attitude only). The clip keeps
the rotors' authority for the attitude: a weak rotor makes the vehicle sink, and a hold that
asks for the lost thrust saturates the rotors (our allocator clips rotor by rotor with no
axis priority). Our numpy plant has no translation and uses T = m g.

Not supported: RotorPy's own sensors (``Imu``, motion capture), wind, ground contact and
its controllers; RotorPy's motor noise (``motor_noise_std``, drawn from numpy's global
generator) is set to zero. A lost rotor's effectiveness scales its thrust k_eta w^2 and its
reaction torque k_m w^2; RotorPy's rotor drag (H force), flapping and translational lift
terms of that rotor are not scaled (zero for ``ours`` and ``px4-sih``).
"""

from __future__ import annotations

import importlib
import math
from dataclasses import dataclass

import numpy as np

from ..errors import ScenarioError, UsageError

__all__ = ["VEHICLES", "Vehicle", "vehicle_for", "quat_from_euler", "euler_from_quat",
           "rotorpy_problem", "rotorpy_run", "simulate_rotorpy", "faulty_multirotor_class",
           "ALTITUDE_GAINS", "ALTITUDE_AUTHORITY"]

MISSING = "RotorPy is not installed; mjftc rotorpy needs it: pip install -e '.[rotorpy]'"

#: --vehicle names: ours (the scenario's [plant]) or RotorPy 3.0.0's packaged parameter files
VEHICLES = {
    "ours": None,
    "px4-sih": "px4_sihsim_quadx_params",
    "hummingbird": "hummingbird_params",
    "crazyflie": "crazyflie_params",
    "crazyflie-brushless": "crazyfliebrushless_params",
}

#: altitude hold (k_p 1/s^2, k_d 1/s): critically damped at 2 rad/s
ALTITUDE_GAINS = (4.0, 4.0)
#: its correction is clipped to this fraction of g: the attitude keeps the rotors' authority
#: (the allocator clips rotor by rotor with no axis priority; an unbounded hold, asking for
#: the thrust a weak rotor lost, saturated 44 % of the samples and tripled the attitude error)
ALTITUDE_AUTHORITY = 0.05


def _rotorpy():
    """The rotorpy package, or a one-line UsageError naming the install command."""
    try:
        import rotorpy.vehicles.multirotor  # noqa: F401
    except ImportError:
        raise UsageError(MISSING) from None
    import rotorpy

    return rotorpy


# ------------------------------------------------------------------ conventions
def quat_from_euler(angles) -> np.ndarray:
    """RotorPy's attitude quaternion [i, j, k, w] of the ZYX Euler angles (phi, theta, psi)
    of eqs. (1)-(3): R = Rz(psi) Ry(theta) Rx(phi), body to world."""
    phi, th, psi = (0.5 * float(a) for a in angles)
    cf, sf, ct, st, cp, sp = (math.cos(phi), math.sin(phi), math.cos(th), math.sin(th),
                              math.cos(psi), math.sin(psi))
    return np.array([sf * ct * cp - cf * st * sp,
                     cf * st * cp + sf * ct * sp,
                     cf * ct * sp - sf * st * cp,
                     cf * ct * cp + sf * st * sp])


def euler_from_quat(q, psi_near: float | None = None) -> np.ndarray:
    """ZYX Euler angles (phi, theta, psi) of RotorPy's quaternion [i, j, k, w]; ``psi_near``
    picks psi's branch (the one nearest it: a continuous yaw over a run)."""
    x, y, z, w = (float(v) for v in q)
    n = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    phi = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    th = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    psi = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    if psi_near is not None:
        psi = psi_near + math.remainder(psi - psi_near, 2.0 * math.pi)
    return np.array([phi, th, psi])


# ------------------------------------------------------------------ vehicles
@dataclass
class Vehicle:
    """One vehicle as both sides see it.

    ``quad_params``: RotorPy's parameter dict (RotorPy's rotor order); ``section``: our
    ``[plant]`` of the same vehicle (the scenario's rotor numbering) from which the flight
    computer is designed; ``perm[j]``: RotorPy's index of our rotor j; ``gravity`` (m/s^2)
    of RotorPy's world.
    """

    name: str
    quad_params: dict
    section: object
    perm: np.ndarray
    gravity: float

    def to_json(self) -> dict:
        """The parameters used, JSON-ready (vehicle.json)."""
        qp = {k: (v.tolist() if isinstance(v, np.ndarray) else
                  {kk: vv.tolist() for kk, vv in v.items()} if isinstance(v, dict) else v)
              for k, v in self.quad_params.items()}
        return {"vehicle": self.name,
                "source": ("the scenario's [plant] (Table 1 body, PX4 SIH rotors)"
                           if self.name == "ours" else
                           f"rotorpy 3.0.0 rotorpy/vehicles/{VEHICLES[self.name]}.py"),
                "rotorpy_quad_params": qp, "gravity": self.gravity,
                "rotor_of_ours": [int(i) + 1 for i in self.perm],
                "plant_for_the_flight_computer": self.section.model_dump(mode="json")}


def _ours(section) -> Vehicle:
    from ..model.plants.rotors import RotorVehicle

    veh = RotorVehicle(section, np.ones((1, 4)))
    pos = {f"r{j + 1}": np.array([veh.positions[j, 0], veh.positions[j, 1], 0.0])
           for j in range(4)}
    qp = {"mass": section.mass, "Ixx": section.Ix, "Iyy": section.Iy, "Izz": section.Iz,
          "Ixy": 0.0, "Ixz": 0.0, "Iyz": 0.0, "num_rotors": 4, "rotor_pos": pos,
          "rotor_directions": np.asarray(section.spin_directions, float),
          "rI": np.zeros(3), "c_Dx": 0.0, "c_Dy": 0.0, "c_Dz": 0.0,
          "k_eta": section.thrust_coefficient, "k_m": section.drag_coefficient,
          "k_d": 0.0, "k_z": 0.0, "k_h": 0.0, "k_flap": 0.0,
          "tau_m": section.motor_time_constant, "rotor_speed_min": section.rotor_speed_min,
          "rotor_speed_max": section.rotor_speed_max, "motor_noise_std": 0.0}
    return Vehicle("ours", qp, section, np.arange(4), float(section.gravity))


def _packaged(name: str, section) -> Vehicle:
    """RotorPy's parameter file ``name`` and our [plant] of the same vehicle: the rotors
    matched to the scenario's numbering by azimuth (frame x), spins taken from RotorPy."""
    from ..model.plants.rotor_data import FRAME_ANGLES_DEG

    _rotorpy()
    mod = importlib.import_module(f"rotorpy.vehicles.{VEHICLES[name]}")
    qp = dict(mod.quad_params)
    qp["motor_noise_std"] = 0.0
    if qp["num_rotors"] != 4 or any(qp.get(k, 0.0) != 0.0 for k in ("Ixy", "Ixz", "Iyz")):
        raise ScenarioError(f"vehicle={name}: not a four-rotor vehicle with a diagonal "
                            "inertia; mjftc's design model needs both")
    pos = np.array([np.asarray(v, float) for v in qp["rotor_pos"].values()])
    arm = np.hypot(pos[:, 0], pos[:, 1])
    az = np.degrees(np.arctan2(pos[:, 1], pos[:, 0]))
    ours = np.asarray(FRAME_ANGLES_DEG["x"])
    diff = np.abs(((az[None, :] - ours[:, None]) + 180.0) % 360.0 - 180.0)
    perm = np.argmin(diff, axis=1)
    if sorted(perm) != [0, 1, 2, 3] or diff[np.arange(4), perm].max() > 1.0 \
            or np.ptp(arm) > 1e-9 * arm.max() or np.any(pos[:, 2] != 0.0):
        raise ScenarioError(f"vehicle={name}: its rotors are not a planar X at equal arms "
                            f"(azimuths {np.round(az, 1).tolist()} deg); mjftc's frame 'x' "
                            "needs -45, 135, 45, -135 deg")
    dirs = np.asarray(qp["rotor_directions"], float)
    upd = {"mass": qp["mass"], "gravity": 9.81, "Ix": qp["Ixx"], "Iy": qp["Iyy"],
           "Iz": qp["Izz"], "frame": "x", "arm_length": float(arm[0]),
           "thrust_coefficient": qp["k_eta"], "drag_coefficient": qp["k_m"],
           "spin_directions": [int(dirs[perm[j]]) for j in range(4)],
           "motor_time_constant": qp["tau_m"], "rotor_speed_min": float(qp["rotor_speed_min"]),
           "rotor_speed_max": float(qp["rotor_speed_max"])}
    sec = type(section).model_validate({**section.model_dump(), **upd})
    # RotorPy's world has g = 9.81 m/s^2 (Multirotor.g)
    return Vehicle(name, qp, sec, perm, 9.81)


def vehicle_for(section, name: str = "ours") -> Vehicle:
    """The vehicle ``name`` (:data:`VEHICLES`) for a scenario whose ``[plant]`` is
    ``section`` (kind ``quadrotor-rotors``)."""
    if name not in VEHICLES:
        raise UsageError(f"vehicle={name!r}: unknown; valid: {', '.join(VEHICLES)}")
    return _ours(section) if name == "ours" else _packaged(name, section)


# ------------------------------------------------------------------ the faulty Multirotor
_CLASS = None


def faulty_multirotor_class():
    """:class:`FaultyMultirotor`, a subclass of RotorPy's ``Multirotor`` (made on first use,
    so that importing this module does not need RotorPy)."""
    global _CLASS
    if _CLASS is not None:
        return _CLASS
    _rotorpy()
    from rotorpy.vehicles.multirotor import Multirotor

    class FaultyMultirotor(Multirotor):
        """RotorPy's multirotor with per-rotor effectiveness and a body torque.

        ``effectiveness`` (num_rotors,), RotorPy's rotor order: rotor i gives e_i of its
        thrust k_eta w_i^2 and of its reaction torque k_m w_i^2 (the loss taken out of
        RotorPy's own wrench, :meth:`compute_body_wrench`). ``torque`` (3, 3): the body
        torque g (N m) at the start, middle and end of the interval being integrated, over
        which it is interpolated quadratically (the three points RK4 evaluates g at in our
        loop). ``gravity`` sets RotorPy's world g (its default 9.81 m/s^2)."""

        def __init__(self, quad_params, initial_state, gravity=None, **kw):
            super().__init__(quad_params, initial_state=initial_state, **kw)
            if gravity is not None:
                self.g = float(gravity)
                self.weight = np.array([0.0, 0.0, -self.mass * self.g])
            self.effectiveness = np.ones(self.num_rotors)
            self.torque = np.zeros((3, 3))
            self._span = 1.0
            self._t = 0.0

        def step(self, state, control, t_step):
            self._span = float(t_step)
            return super().step(state, control, t_step)

        def _s_dot_fn(self, t, s, cmd_rotor_speeds):
            self._t = t
            return super()._s_dot_fn(t, s, cmd_rotor_speeds)

        def compute_body_wrench(self, body_rates, rotor_speeds, body_airspeed_vector):
            F, M = super().compute_body_wrench(body_rates, rotor_speeds,
                                               body_airspeed_vector)
            lost = (self.effectiveness - 1.0) * rotor_speeds ** 2  # (e_i - 1) w_i^2
            t_lost = self.k_eta * lost
            F = F + np.array([0.0, 0.0, t_lost.sum()])
            # r_i x (dt_i e_z) = (y_i dt_i, -x_i dt_i, 0), and the reaction torque about z
            geo = self.rotor_geometry
            M = M + np.array([geo[:, 1] @ t_lost, -(geo[:, 0] @ t_lost),
                              self.k_m * (self.rotor_dir @ lost)])
            # g(t): quadratic through (0, g_a), (1/2, g_m), (1, g_b) in s = t / span
            s = self._t / self._span
            ga, gm, gb = self.torque
            g = ga + s * (-3.0 * ga + 4.0 * gm - gb) + s * s * (2.0 * ga - 4.0 * gm + 2.0 * gb)
            return F, M + g

    _CLASS = FaultyMultirotor
    return _CLASS


# ------------------------------------------------------------------ problem and run
def rotorpy_problem(scenario, vehicle: str = "ours", *, seed=None, horizon=None,
                    observer=None, controller=None):
    """(Scenario, Problem, Vehicle): the scenario with ``[plant]`` of ``vehicle`` (the
    flight computer is designed for the vehicle it flies), overrides as ``mjftc simulate``."""
    from ..api import prepare
    from ..scenario.assemble import build_problem

    _rotorpy()
    sc, pb = prepare(scenario, seed=seed, horizon=horizon, observer=observer,
                     controller=controller)
    if sc.plant.kind != "quadrotor-rotors":
        raise ScenarioError(f"plant.kind = {sc.plant.kind!r}: RotorPy flies a rotor vehicle; "
                            "use a scenario of kind 'quadrotor-rotors' (e.g. qdrone-rotors)")
    veh = vehicle_for(sc.plant, vehicle)
    if vehicle != "ours":
        base = sc.base_dir  # a gains file beside the scenario stays found
        sc = sc.model_copy(deep=True)
        sc.base_dir = base
        sc.plant = veh.section
        sc.description = f"{sc.description} (vehicle: RotorPy's {vehicle})"
        pb = build_problem(sc)
    return sc, pb, veh


def rotorpy_run(problem, vehicle: Vehicle, seed: int, run: int = 0, path=None):
    """Run ``run`` of ``problem`` on RotorPy's ``vehicle``: a
    :class:`~mjftc.sim.result.SimResult` of one run in ``simulate``'s layout (x: the angles
    from RotorPy's quaternion and its body rates; ``plant``: rotor speeds, commands, the
    believed mode, saturation), ``engine = "rotorpy"``. ``path`` overrides the mode path.

    RotorPy's ``Multirotor.step`` draws its motor noise (zero here) from numpy's global
    generator on every step; that generator's state is restored afterwards, so that using
    the library changes nothing global."""
    saved = np.random.get_state()
    try:
        return _run(problem, vehicle, seed, run, path)
    finally:
        np.random.set_state(saved)


def _run(problem, vehicle: Vehicle, seed: int, run: int, path):
    from ..flight import FlightComputer
    from ..model.mode_information import believed_path
    from ..model.plants.rotors import RotorLoop, build_vehicle
    from ..model.sensors import SensorStream
    from ..sim.reference import _mode_at, _out_of_bound
    from ..sim.result import SimResult

    cls = faulty_multirotor_class()
    sc = problem.scenario
    _, x0, prm, drawn = problem.draw_run(seed, run)
    path = drawn if path is None else path
    belief = believed_path(path, sc.mode_information)
    sysm, sig = problem.system, problem.signals
    ours = build_vehicle(sc.plant, sysm.n_modes)
    loop = RotorLoop(ours, sysm)
    Ts, K = problem.Ts, problem.nsteps
    fc = FlightComputer.from_problem(problem, params=prm)
    sensors = SensorStream(sc.sensors, RotorLoop.imu_channels, seed, run, Ts, K)
    perm = vehicle.perm
    eff_rp = np.ones((sysm.n_modes, 4))
    eff_rp[:, perm] = ours.eff
    mass, grav = ours.mass, vehicle.gravity
    w_hover = math.sqrt(mass * grav / (4.0 * ours.kF))
    t_max = 4.0 * ours.kF * ours.w_max ** 2
    state = {"x": np.zeros(3), "v": np.zeros(3), "q": quat_from_euler(x0[:3]),
             "w": np.array(x0[3:6], float), "wind": np.zeros(3),
             "rotor_speeds": np.full(4, w_hover)}
    mr = cls(vehicle.quad_params, dict(state), gravity=grav,
             control_abstraction="cmd_motor_speeds", aero=True)
    n, m, r = sysm.n, sysm.m, sysm.r
    rec = {k: np.zeros(s) for k, s in (("x", (K + 1, n)), ("xhat", (K + 1, n)),
                                       ("g", (K + 1, r)), ("ghat", (K + 1, r)),
                                       ("u", (K + 1, m)), ("w", (K + 1, 4)),
                                       ("cmd", (K + 1, 4)))}
    mode, bel, sat_rec = np.zeros(K + 1, np.int64), np.zeros(K + 1, np.int64), \
        np.zeros(K + 1, bool)
    ptimes, pmodes = [float(v) for v in path.times], [int(v) for v in path.modes]
    btimes, bmodes = [float(v) for v in belief.times], [int(v) for v in belief.modes]
    breaks = sig.breaks()
    bound = sc.simulation.divergence_bound
    kp, kd = ALTITUDE_GAINS
    psi = float(x0[2])
    div_step, div_state = -1, -1

    def g_at(t, left=False):
        return sig.evaluate("g", [t], prm, left=left)[0]

    for k in range(K + 1):
        t = k * Ts
        ang = euler_from_quat(state["q"], psi)
        psi = ang[2]
        xd = np.concatenate([ang, state["w"]])
        i = _mode_at(ptimes, pmodes, t)
        b = _mode_at(btimes, bmodes, t)
        y = loop.measure(i, xd)
        u = fc.step(t, y if sensors.ideal else sensors.seen(k, y), b + 1)
        tilt = max(math.cos(ang[0]) * math.cos(ang[1]), 0.5)
        acc = -kp * state["x"][2] - kd * state["v"][2]
        lim = ALTITUDE_AUTHORITY * grav
        thrust = mass * (grav + min(max(acc, -lim), lim)) / tilt
        cmd, sat = ours.allocator(min(max(thrust, 0.0), t_max),
                                  u + fc.known_input(t))
        rec["x"][k], rec["xhat"][k], rec["ghat"][k], rec["u"][k] = xd, fc.xhat, fc.ghat, u
        rec["g"][k], rec["w"][k] = g_at(t), state["rotor_speeds"][perm]
        rec["cmd"][k], mode[k], bel[k], sat_rec[k] = cmd, i, b, sat
        if k == K:
            break
        control = {"cmd_motor_speeds": cmd[np.argsort(perm)]}
        cuts = [t, *sorted({s for s in [*ptimes[1:], *breaks.tolist()]
                            if t < s < (k + 1) * Ts}), (k + 1) * Ts]
        for a, e in zip(cuts[:-1], cuts[1:], strict=True):
            mr.effectiveness = eff_rp[_mode_at(ptimes, pmodes, a)]
            mr.torque = np.array([g_at(a), g_at(0.5 * (a + e)), g_at(e, True)])
            state = mr.step(state, control, e - a)
        xp = np.concatenate([euler_from_quat(state["q"], psi), state["w"],
                             state["rotor_speeds"]])
        bad = _out_of_bound(xp, fc.observer, bound)
        if bad >= 0:
            div_step, div_state = k + 1, bad
            break
    pl = {"x": rec["w"][None], "x_names": tuple(RotorLoop.command_names),
          "command": rec["cmd"][None], "command_names": tuple(RotorLoop.command_names),
          "believed": bel[None], "saturated": sat_rec[None]}
    return SimResult(
        problem=problem, seed=int(seed), runs=np.array([run]), t=np.arange(K + 1) * Ts,
        mode=mode[None], x=rec["x"][None], xhat=rec["xhat"][None], g=rec["g"][None],
        ghat=rec["ghat"][None], u=rec["u"][None], diverged=np.array([div_step >= 0]),
        div_step=np.array([div_step]), div_state=np.array([div_state]), paths=[path],
        engine="rotorpy", plant=pl)


def simulate_rotorpy(scenario, vehicle: str = "ours", *, seed=None, horizon=None,
                     observer=None, controller=None, run: int = 0, path=None):
    """One run of ``scenario`` on RotorPy's ``vehicle``: (SimResult, Vehicle)."""
    sc, pb, veh = rotorpy_problem(scenario, vehicle, seed=seed, horizon=horizon,
                                  observer=observer, controller=controller)
    return rotorpy_run(pb, veh, seed=sc.simulation.seed, run=run, path=path), veh
