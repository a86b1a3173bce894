"""RotorPy as an independent plant (mjftc.integrations.rotorpy, docs/ROTORS_ROTORPY.md).

Our side is the numpy rotor plant (RotorVehicle.rhs integrated by the reference loop's RK4)
and the numpy reference loop: no kernel is compiled here.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import mjftc
from mjftc.api import prepare
from mjftc.integrations.rotorpy import (
    euler_from_quat,
    faulty_multirotor_class,
    quat_from_euler,
    rotorpy_problem,
    rotorpy_run,
    vehicle_for,
)
from mjftc.model.markov import ModePath
from mjftc.model.mode_information import ModeInformation
from mjftc.model.plants.allocation import mixer
from mjftc.model.plants.rotors import build_vehicle
from mjftc.sim.reference import _rk4

Ts, K = 1e-3, 2000  # 2 s at 1 kHz

#: open-loop agreement, rad and rad/s over 2 s. Both sides integrate the same equations in
#: different coordinates (RotorPy: quaternion, solve_ivp RK45 at its default tolerances on
#: each 1 ms interval; ours: Euler angles, one RK4 step of 1 ms). Measured: 1.9e-9 rad,
#: 1.6e-9 rad/s, and that is our RK4's truncation error: halving its step moves our result
#: by 1.6e-9 and brings it within 1e-10 of RotorPy's. 1e-6 leaves a margin of 500 for other
#: platforms' rounding; a convention error (test below) is 1e-2 or more.
TOL_ANGLE, TOL_RATE = 1e-6, 1e-6


@pytest.fixture(scope="module")
def rotor_problem():
    return prepare("qdrone-rotors")


def _commands(hover: float):
    """Rotor speed commands (K, 4), rad/s, our numbering: doublets in roll and pitch, a yaw
    step, a roll+pitch chirp from 1 Hz to 5.5 Hz over the second second, a collective step,
    and rotors 1, 3 sped up by 1/sqrt(0.7) around the window of mode 4 (rotors 1, 3 at
    70 %) so that the fault does not tumble the vehicle."""
    t = np.arange(K) * Ts
    roll, pitch, yaw = (np.array(v, float) for v in ([-1, 1, 1, -1], [-1, 1, -1, 1],
                                                     [-1, -1, 1, 1]))
    cmd = np.full((K, 4), hover)
    cmd += 3.0 * np.outer((t >= 0.1) & (t < 0.3), roll) - 3.0 * np.outer((t >= 0.3) & (t < 0.5),
                                                                         roll)
    cmd += 2.0 * np.outer((t >= 0.5) & (t < 0.7), pitch) - 2.0 * np.outer((t >= 0.7) & (t < 0.9),
                                                                          pitch)
    cmd += 10.0 * np.outer(t >= 0.2, yaw)
    chirp = (t >= 1.0) * 2.0 * np.sin(2 * np.pi * (t - 1.0) * (1.0 + 2.25 * (t - 1.0)))
    cmd += np.outer(chirp, roll + pitch)
    cmd += np.outer(20.0 * (t >= 1.5), np.ones(4))
    cmd[(t >= 1.15) & (t < 1.35)] *= np.array([1, 0, 1, 0]) * (1 / math.sqrt(0.7) - 1) + 1
    mode = np.where((t >= 1.2) & (t < 1.4), 3, 0)
    return cmd, mode


def _torque(t):
    """A body torque g(t), N m, through the torque channel of both plants."""
    return np.array([0.01, -0.01, 0.005]) * math.sin(3.0 * t)


X0 = np.array([0.1, -0.1, 0.3, 0.0, 0.0, 0.0])


def _ours(problem, cmd, mode):
    sc, pb = problem
    veh = build_vehicle(sc.plant, pb.system.n_modes)
    xp = np.concatenate([X0, np.full(4, veh.hover_speed)])
    out = [xp]
    for k in range(K):
        a = k * Ts
        xp = _rk4(xp, a, a + Ts, 1,
                  lambda ts, z, end, k=k: veh.rhs(mode[k], z, cmd[k], _torque(ts)))
        out.append(xp)
    return np.array(out)


def _rotorpy(problem, cmd, mode, steps=K, perm=None, spins=None, order=None):
    """RotorPy's vehicle of the scenario on the same commands; ``perm``/``spins``/``order``
    plant a convention error (a rotor numbering, spin directions, a quaternion order)."""
    sc, pb = problem
    veh = vehicle_for(sc.plant, "ours")
    qp = dict(veh.quad_params)
    if perm is not None:
        names = list(qp["rotor_pos"])
        qp["rotor_pos"] = {names[j]: qp["rotor_pos"][names[perm[j]]] for j in range(4)}
    if spins is not None:
        qp["rotor_directions"] = np.asarray(spins, float)
    eff = np.asarray(sc.plant.effectiveness, float)
    hover = build_vehicle(sc.plant, 4).hover_speed
    q0 = quat_from_euler(X0[:3])
    if order is not None:
        q0 = q0[order]
    st = {"x": np.zeros(3), "v": np.zeros(3), "q": q0, "w": X0[3:].copy(),
          "wind": np.zeros(3), "rotor_speeds": np.full(4, hover)}
    mr = faulty_multirotor_class()(qp, dict(st), gravity=veh.gravity)
    psi = X0[2]
    out = [np.concatenate([X0, st["rotor_speeds"]])]
    for k in range(steps):
        a = k * Ts
        mr.effectiveness = eff[mode[k]]
        mr.torque = np.array([_torque(a), _torque(a + 0.5 * Ts), _torque(a + Ts)])
        st = mr.step(st, {"cmd_motor_speeds": cmd[k]}, Ts)
        e = euler_from_quat(st["q"], psi)
        psi = e[2]
        out.append(np.concatenate([e, st["w"], st["rotor_speeds"]]))
    return np.array(out)


@pytest.fixture(scope="module")
def open_loop(rotor_problem):
    cmd, mode = _commands(build_vehicle(rotor_problem[0].plant, 4).hover_speed)
    return cmd, mode, _ours(rotor_problem, cmd, mode)


# ------------------------------------------------------------------ conventions
def test_quaternion_conversions_match_scipy():
    """RotorPy's [i, j, k, w] against scipy's ZYX (intrinsic: Rz(psi) Ry(theta) Rx(phi))."""
    rng = np.random.default_rng(3)
    for _ in range(50):
        ang = rng.uniform([-3, -1.5, -3], [3, 1.5, 3])
        ref = Rotation.from_euler("ZYX", ang[::-1]).as_quat()  # scalar last
        q = quat_from_euler(ang)
        assert np.allclose(q, ref, atol=1e-14) or np.allclose(q, -ref, atol=1e-14)
        assert np.allclose(euler_from_quat(q), ang, atol=1e-12)
        # body to world: R e_z is the thrust direction, as RotorPy rotates its forces
        R = Rotation.from_quat(q).as_matrix()
        phi, th = ang[0], ang[1]
        assert np.allclose(R[:, 2], [math.cos(ang[2]) * math.sin(th) * math.cos(phi)
                                     + math.sin(ang[2]) * math.sin(phi),
                                     math.sin(ang[2]) * math.sin(th) * math.cos(phi)
                                     - math.cos(ang[2]) * math.sin(phi),
                                     math.cos(th) * math.cos(phi)], atol=1e-12)
    # psi continuous across +-pi
    assert euler_from_quat(quat_from_euler([0, 0, 3.2]), psi_near=3.1)[2] == pytest.approx(3.2)


def test_packaged_vehicle_rotor_map_matches_rotorpy_allocation(rotor_problem):
    """RotorPy's own allocation matrix f_to_TM of each packaged vehicle, its rotors put in
    our numbering by the vehicle's map, is our mixer of the [plant] we design for it."""
    from rotorpy.vehicles.multirotor import Multirotor

    for name in ("px4-sih", "hummingbird", "crazyflie", "crazyflie-brushless"):
        veh = vehicle_for(rotor_problem[0].plant, name)
        rp = Multirotor(veh.quad_params)
        ours = build_vehicle(veh.section, 4)
        M = mixer(ours.positions, ours.spins, ours.kF, ours.kM)
        assert np.allclose(rp.f_to_TM[:, veh.perm], M, atol=1e-12), name
        assert ours.J.tolist() == [rp.Ixx, rp.Iyy, rp.Izz]
    # our own vehicle's RotorPy parameters: the rotors, spins and coefficients of RotorPy's
    # PX4 SIH file (where ours come from), rotor for rotor; the body is Table 1's
    from rotorpy.vehicles.px4_sihsim_quadx_params import quad_params as px4

    qp = vehicle_for(rotor_problem[0].plant, "ours").quad_params
    for j in range(4):
        assert np.allclose(qp["rotor_pos"][f"r{j + 1}"], px4["rotor_pos"][f"r{j + 1}"],
                           atol=1e-15)
    assert np.array_equal(qp["rotor_directions"], px4["rotor_directions"])
    for k in ("k_eta", "k_m", "tau_m", "rotor_speed_min", "rotor_speed_max"):
        assert qp[k] == px4[k], k
    # PX4's numbering is RotorPy's px4 file's; the Hummingbird's rotor 1 is front-left
    assert vehicle_for(rotor_problem[0].plant, "px4-sih").perm.tolist() == [0, 1, 2, 3]
    assert vehicle_for(rotor_problem[0].plant, "hummingbird").perm.tolist() == [1, 3, 0, 2]


# ------------------------------------------------------------------ open loop
def test_open_loop_rotor_commands_agree_with_rotorpy(rotor_problem, open_loop):
    """Steps, doublets, a chirp, a fault window and a body torque: RotorPy's vehicle with
    the scenario's parameters and our plant give the same attitude and body rates."""
    cmd, mode, ours = open_loop
    rp = _rotorpy(rotor_problem, cmd, mode)
    # the motion is large enough to mean something
    assert np.abs(ours[:, :3]).max(axis=0).min() > 0.5
    assert np.abs(ours[:, 3:6]).max() > 1.0
    assert np.abs(rp[:, :3] - ours[:, :3]).max() < TOL_ANGLE
    assert np.abs(rp[:, 3:6] - ours[:, 3:6]).max() < TOL_RATE
    assert np.abs(rp[:, 6:] - ours[:, 6:]).max() < 1e-5  # rad/s of rotor speed (~750)


@pytest.mark.parametrize("error", ["rotors 1 and 3 swapped", "spins flipped",
                                   "quaternion [w, i, j, k]"])
def test_a_convention_error_fails_the_cross_validation(rotor_problem, open_loop, error):
    cmd, mode, ours = open_loop
    kw = {"rotors 1 and 3 swapped": {"perm": [2, 1, 0, 3]},
          "spins flipped": {"spins": [1, 1, -1, -1]},
          "quaternion [w, i, j, k]": {"order": [3, 0, 1, 2]}}[error]
    rp = _rotorpy(rotor_problem, cmd, mode, steps=500, **kw)  # 0.5 s is enough to see it
    assert np.abs(rp[:, :6] - ours[:501, :6]).max() > 1e4 * TOL_ANGLE


# ------------------------------------------------------------------ closed loop
def _known(horizon: float):
    sc = mjftc.load_scenario("qdrone-rotors").model_copy(deep=True)
    sc.mode_information = ModeInformation(kind="known")
    sc.simulation.horizon = horizon
    return sc


def _late_max(res) -> float:
    return float(np.abs(res.x[0][res.t >= 3.0, :3]).max())


def test_closed_loop_healthy_on_rotorpy_settles():
    """qdrone-rotors' sensors (BMI088 IMU), mode known, no fault: within 0.02 rad after 3 s."""
    sc = _known(4.0)
    _, pb, veh = rotorpy_problem(sc)
    res = rotorpy_run(pb, veh, seed=1, path=ModePath(np.array([0.0]), np.array([0]), 4.0))
    assert not res.diverged[0]
    assert set(res.mode[0].tolist()) == {0}
    assert np.abs(res.x[0][0, :3]).max() == pytest.approx(0.5)  # it started off level
    assert _late_max(res) < 0.02


#: seed 1, run 8 of qdrone-rotors: modes 1, 4, 1, 3, 1, 4, 3 (switches at 0.18, 1.06, 2.64,
#: 3.05, 3.62, 4.26 s): rotor faults for 81 % of [3, 5] s
FAULTY_RUN = 8
#: FAFE + NFTSM on RotorPy, max |angle| after 3 s under those faults, mode known (measured
#: 0.034 rad over 6 s; our numpy plant on the same path 0.032; docs/ROTORS_ROTORPY.md)
FAULTY_BOUND = 0.06


@pytest.fixture(scope="module")
def faulty_runs():
    sc = _known(5.0)
    out = {}
    for law in ("nftsm", "pd"):
        _, pb, veh = rotorpy_problem(sc, controller=law)
        res = rotorpy_run(pb, veh, seed=1, run=FAULTY_RUN)
        from mjftc.sim.reference import reference_run

        out[law] = res, reference_run(prepare(sc, controller=law)[1], seed=1, run=FAULTY_RUN)
    return out


def test_closed_loop_faulty_fafe_nftsm_bounded_on_rotorpy(faulty_runs):
    res, ours = faulty_runs["nftsm"]
    late = res.t >= 3.0
    assert (res.mode[0][late] > 0).mean() > 0.7  # the faults are there
    assert not res.diverged[0]
    assert _late_max(res) < FAULTY_BOUND
    # the same mode path as the engine's draw, and the believed mode is the true one (known)
    assert np.array_equal(res.mode[0], ours.mode)
    assert np.array_equal(res.plant["believed"][0], res.mode[0])


def test_closed_loop_faulty_laws_rank_the_same_on_both_plants(faulty_runs):
    """NFTSM vs PD on one mode path: RotorPy and our plant agree on each law's late
    attitude error within 25 % (the plants differ by the altitude hold's thrust and
    RotorPy's translation) and on their order. Measured here: PD is the better of the two
    by 8-11 % on both plants (docs/ROTORS_ROTORPY.md): qdrone-rotors' NFTSM gains were
    retuned down for saturation (k2 = 2, epsilon = 3), and with the mode known both laws
    cancel the fault through the same ghat and B_i^+ (eq. (35))."""
    late = {}
    for law, (res, ours) in faulty_runs.items():
        rp_max = _late_max(res)
        ours_max = float(np.abs(ours.x[ours.t >= 3.0, :3]).max())
        assert rp_max == pytest.approx(ours_max, rel=0.25), law
        late[law] = (rp_max, ours_max)
    assert (late["pd"][0] < late["nftsm"][0]) == (late["pd"][1] < late["nftsm"][1])


# ------------------------------------------------------------------ the command
def _short_scenario(tmp_path, horizon=0.5):
    from mjftc.scenario.schema import dump_scenario

    sc = mjftc.load_scenario("qdrone-rotors").model_copy(deep=True)
    sc.simulation.horizon = horizon
    p = tmp_path / "short.toml"
    p.write_text(dump_scenario(sc))
    return p


def test_cli_rotorpy_writes_simulate_files_and_vehicle(tmp_path):
    import json

    from typer.testing import CliRunner

    from mjftc.cli.app import app

    p = _short_scenario(tmp_path)
    r = CliRunner().invoke(app, ["rotorpy", str(p), "--out", str(tmp_path / "rp"),
                                 "--vehicle", "hummingbird", "--seed", "2"])
    assert r.exit_code == 0, r.output
    out = tmp_path / "rp"
    for f in ("trajectory.csv", "metrics.json", "scenario.toml", "gains.json", "vehicle.json"):
        assert (out / f).is_file(), f
    assert list((out / "figures").glob("*.png"))
    # the same columns as mjftc simulate of the rotor scenario
    from mjftc.sim.engine import simulate_problem

    sim = simulate_problem(prepare(str(p), horizon=0.01)[1], seed=2, engine="reference")
    assert (out / "trajectory.csv").read_text().splitlines()[0] == ",".join(sim.columns())
    v = json.loads((out / "vehicle.json").read_text())
    assert v["rotorpy_quad_params"]["mass"] == 0.5  # RotorPy's hummingbird_params.py
    assert v["plant_for_the_flight_computer"]["Ix"] == 3.65e-3
    m = json.loads((out / "metrics.json").read_text())
    assert m["engine"] == "rotorpy"


def test_cli_rotorpy_bad_input_one_line(tmp_path):
    from typer.testing import CliRunner

    from mjftc.cli.app import app

    for args, word in ((["qdrone-rotors", "--vehicle", "nope"], "--vehicle"),
                       (["paper"], "plant.kind")):
        r = CliRunner().invoke(app, ["rotorpy", *args, "--out", str(tmp_path / "x")])
        assert r.exit_code == 2
        lines = r.output.strip().splitlines()
        assert len(lines) == 1 and word in lines[0] and "Traceback" not in r.output
        assert not (tmp_path / "x").exists()


def test_cli_rotorpy_without_the_extra(tmp_path, monkeypatch):
    import sys

    from typer.testing import CliRunner

    from mjftc.cli.app import app

    for name in [m for m in sys.modules if m == "rotorpy" or m.startswith("rotorpy.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "rotorpy", None)  # import rotorpy -> ImportError
    r = CliRunner().invoke(app, ["rotorpy", "qdrone-rotors", "--out", str(tmp_path / "x")])
    assert r.exit_code == 2
    assert r.output.strip().splitlines() == [
        "error: RotorPy is not installed; mjftc rotorpy needs it: pip install -e '.[rotorpy]'"]
    assert not (tmp_path / "x").exists()


def _global_rng_state():
    _, key, pos, has_gauss, cached = np.random.get_state()
    return key.tolist(), pos, has_gauss, cached


def test_delayed_mode_and_imu_as_our_loop_sees_them(monkeypatch):
    """The packaged scenario's sensors (BMI088 IMU from the sensors' own generator) and mode
    learnt 50 ms late reach the computer on RotorPy as in our loop: the believed mode
    switches 50 samples after the true one, and the estimates follow our loop's to 1e-4.
    Level start and no altitude feedback, so that the thrusts differ only by RotorPy's tilt
    compensation m g / (cos phi cos theta) against our m g (0.3 % in the fault's transient
    tilt: measured 1.2e-5 in the estimates); a different noise draw would move the
    estimates by the noise, about 2e-3 rad in the angles."""
    import mjftc.integrations.rotorpy as rp
    from mjftc.sim.reference import reference_run

    monkeypatch.setattr(rp, "ALTITUDE_GAINS", (0.0, 0.0))
    sc = mjftc.load_scenario("qdrone-rotors").model_copy(deep=True)
    sc.simulation.horizon = 0.3
    sc.initial.x = [0.0] * 6
    assert sc.mode_information.kind == "delayed" and sc.sensors.model == "imu"
    path = ModePath(np.array([0.0, 0.1005]), np.array([0, 1]), 0.3)  # between samples
    _, pb, veh = rotorpy_problem(sc)
    before = _global_rng_state()
    res = rotorpy_run(pb, veh, seed=1, path=path)
    ours = reference_run(pb, seed=1, run=0, path=path)
    bel = res.plant["believed"][0]
    assert np.flatnonzero(np.diff(res.mode[0]))[0] + 1 == 101
    assert np.flatnonzero(np.diff(bel))[0] + 1 == 151
    assert np.array_equal(bel, ours.believed)
    assert np.abs(res.xhat[0] - ours.xhat).max() < 1e-4
    assert _global_rng_state() == before  # numpy's global generator untouched
    assert np.abs(res.x[0][:, :3] - ours.x[:, :3]).max() < 1e-4  # angles; rates 3e-4 rad/s
