"""The rotor vehicle (plant kind quadrotor-rotors) against the same physics written again here
from the paper's eqs. (6)-(8) and r x F (solve_ivp), its hover linearisation against the
design model (13) by finite differences, and the motor lag against the exponential."""

import math

import numpy as np
import pytest
import scipy.integrate

from mjftc.model.markov import Generator
from mjftc.model.plants.rotors import (
    DEFAULT_ROTOR_EFFECTIVENESS,
    QuadrotorRotors,
    RotorsSection,
    RotorVehicle,
)
from mjftc.sim.reference import _rk4

PI_52 = [[-0.36, 0.16, 0.16, 0.04], [0.64, -0.84, 0.16, 0.04],
         [0.64, 0.16, -0.84, 0.04], [0.64, 0.16, 0.16, -0.96]]


def _vehicle(**over):
    return RotorVehicle(RotorsSection(**over), DEFAULT_ROTOR_EFFECTIVENESS)


def _independent_rhs(veh, mode, xp, w_cmd, g):
    """Eqs. (6)-(8) as printed (Euler rates by solving (6), J w' = M - w x J w with
    np.cross), the rotor forces as r_i x F_i in 3-D, drag torque s_i e_i k_M w_i^2 e_z."""
    phi, th = xp[0], xp[1]
    wb, w = xp[3:6], xp[6:10]
    # eq. (6): [p q r] = E [phi' theta' psi']
    E = np.array([[1, 0, -math.sin(th)],
                  [0, math.cos(phi), math.sin(phi) * math.cos(th)],
                  [0, -math.sin(phi), math.cos(phi) * math.cos(th)]])
    euler = np.linalg.solve(E, wb)
    e = veh.eff[mode]
    tau = np.array(g, float).copy()
    for i in range(4):
        r = np.array([*veh.positions[i], 0.0])
        F = np.array([0.0, 0.0, veh.kF * e[i] * w[i] ** 2])
        tau += np.cross(r, F) + np.array([0, 0, veh.spins[i] * veh.kM * e[i] * w[i] ** 2])
    J = np.diag(veh.J)
    wdot = np.linalg.solve(J, tau - np.cross(wb, J @ wb))
    return np.concatenate([euler, wdot, (w_cmd - w) / veh.tau_m])


@pytest.mark.parametrize("frame", ["x", "+"])
def test_rhs_equals_equations_written_independently(frame):
    veh = _vehicle(frame=frame)
    rng = np.random.default_rng(3)
    worst = 0.0
    for _ in range(50):
        xp = np.concatenate([rng.uniform(-1.2, 1.2, 3), rng.uniform(-5, 5, 3),
                             rng.uniform(0, 1000, 4)])
        cmd, g, mode = rng.uniform(0, 1000, 4), rng.uniform(-0.3, 0.3, 3), rng.integers(4)
        a = veh.rhs(mode, xp, cmd, g)
        b = _independent_rhs(veh, mode, xp, cmd, g)
        worst = max(worst, np.max(np.abs(a - b) / (1.0 + np.abs(b))))
    assert worst < 1e-12


def test_integrated_plant_equals_solve_ivp():
    """The plant's rhs under the reference loop's RK4 (1e-4 s steps) and solve_ivp (DOP853,
    rtol 1e-11) of the independent equations agree over 0.5 s of a tumbling, faulty vehicle
    (mode 4, unequal rotor commands, a torque disturbance)."""
    veh = _vehicle()
    x0 = np.array([0.3, -0.4, 0.8, 1.5, -2.0, 0.7, 600, 900, 700, 800], float)
    cmd = np.array([900.0, 650.0, 800.0, 720.0])
    g = np.array([0.02, -0.01, 0.005])
    T = 0.5
    sol = scipy.integrate.solve_ivp(lambda t, z: _independent_rhs(veh, 3, z, cmd, g), (0, T),
                                    x0, method="DOP853", rtol=1e-11, atol=1e-11)
    x = _rk4(x0, 0.0, T, 5000, lambda t, z, end: veh.rhs(3, z, cmd, g))
    err = np.abs(x - sol.y[:, -1]) / (1.0 + np.abs(sol.y[:, -1]))
    assert np.max(err) < 1e-8, err
    assert np.max(np.abs(x[:6] - x0[:6])) > 0.1  # it did move


@pytest.mark.parametrize("mode", range(4))
def test_hover_linearisation_is_the_design_model(mode):
    """Central differences of the nonlinear rhs at hover, the rotors settled at the allocated
    speeds for u (w = w_cmd(u)): d/dx = A = [[0, I], [0, 0]] and d/du = B_i of the design model
    (13) the plant kind hands to the flight computer; at x = 0, u = 0 the torque is the stated
    hover torque d_i (zero when healthy). The healthy B_1 is eq. (13)'s [0; J^-1]."""
    veh = _vehicle()
    sysm = QuadrotorRotors.system(RotorsSection(), Generator(PI_52))

    def f(x, u):
        w = veh.allocator(veh.hover_thrust, u)[0]
        return veh.rhs(mode, np.concatenate([x, w]), w, np.zeros(3))[:6]

    h = 1e-6
    x0, u0 = np.zeros(6), np.zeros(3)
    Ax = np.column_stack([(f(x0 + h * e, u0) - f(x0 - h * e, u0)) / (2 * h) for e in np.eye(6)])
    Bu = np.column_stack([(f(x0, u0 + h * e) - f(x0, u0 - h * e)) / (2 * h) for e in np.eye(3)])
    np.testing.assert_allclose(Ax, sysm.A[mode], atol=1e-6)
    np.testing.assert_allclose(Bu, sysm.B[mode], rtol=1e-6, atol=1e-4)
    np.testing.assert_allclose(f(x0, u0)[3:] * veh.J, veh.hover_torque(mode), atol=1e-9)
    if mode == 0:
        np.testing.assert_allclose(sysm.B[0][3:], np.diag(1 / np.array([0.010, 0.008, 0.015])),
                                   rtol=1e-12, atol=1e-10)
        np.testing.assert_allclose(veh.hover_torque(0), 0, atol=1e-12)
    else:
        off = sysm.B[mode][3:] * veh.J[:, None]
        assert np.max(np.abs(off - np.diag(np.diag(off)))) > 0.01  # B_i is not diagonal


def test_first_order_terms_small_angle():
    """Away from hover the rhs differs from the design model by second-order terms only:
    halving the state shrinks the mismatch by about 4."""
    veh = _vehicle()
    sysm = QuadrotorRotors.system(RotorsSection(), Generator(PI_52))
    d = np.array([0.02, -0.03, 0.01, 0.4, -0.3, 0.5])
    w = np.full(4, veh.hover_speed)
    miss = []
    for s in (1.0, 0.5, 0.25):
        x = s * d
        nl = veh.rhs(0, np.concatenate([x, w]), w, np.zeros(3))[:6]
        miss.append(np.max(np.abs(nl - sysm.A[0] @ x)))
    assert 3.5 < miss[0] / miss[1] < 4.5 and 3.5 < miss[1] / miss[2] < 4.5, miss


def test_motor_lag_step_is_first_order_exponential():
    """One rotor commanded from hover to 900 rad/s: w(t) = w_c + (w_0 - w_c) exp(-t / tau_m);
    the others stay at hover."""
    veh = _vehicle()
    w0 = veh.hover_speed
    cmd = np.array([900.0, w0, w0, w0])
    x = np.concatenate([np.zeros(6), np.full(4, w0)])
    ts = np.linspace(0.0, 0.25, 26)
    worst = 0.0
    for a, b in zip(ts[:-1], ts[1:], strict=True):
        x = _rk4(x, a, b, 10, lambda t, z, end: veh.rhs(0, z, cmd, np.zeros(3)))
        want = 900.0 + (w0 - 900.0) * math.exp(-b / veh.tau_m)
        worst = max(worst, abs(x[6] - want))
    assert worst < 1e-6 * 900.0
    np.testing.assert_allclose(x[7:10], w0, rtol=1e-12)


def test_thrust_to_weight_about_two_with_table_1():
    veh = _vehicle()
    assert 1.7 < veh.thrust_to_weight < 2.1
    np.testing.assert_allclose(4 * veh.kF * veh.hover_speed ** 2, 1.121 * 9.80, rtol=1e-12)


@pytest.mark.parametrize("mode", [0, 1, 3])
def test_idealised_switches_give_the_design_model_exactly(mode):
    """rigid_body = "linear", motor_lag = false, saturation = false: at any state (not only
    hover) the vehicle's derivative is the design model's (13), A x + B_i u, plus the
    torque channels F (g + d_i) (d_i the hover torque the weak rotor leaves), for a torque u
    that would saturate the rotors (no clipping: exact)."""
    from mjftc.api import prepare
    from mjftc.model.plants.rotors import QuadrotorRotors
    from mjftc.scenario.schema import resolve_scenario, scenario_dict, scenario_from_dict

    d = scenario_dict(resolve_scenario("qdrone-rotors"))
    d["plant"] = {**d["plant"], "rigid_body": "linear", "motor_lag": False,
                  "saturation": False}
    _, pb = prepare(scenario_from_dict(d, "ideal"))
    loop = QuadrotorRotors.loop(pb)
    veh, sysm = loop.vehicle, pb.system
    rng = np.random.default_rng(mode)
    x = np.concatenate([rng.normal(scale=0.5, size=6), np.full(4, 100.0)])
    u = np.array([1.0, -0.6, 0.02])  # beyond w_max on a rotor (would clip), thrusts > 0
    cmd, sat = loop.actuate(u, np.zeros(3))
    assert sat and np.max(cmd) > veh.w_max
    assert np.all(veh.allocator.thrusts(veh.hover_thrust, u) > 0)
    xp = loop.hold(x, cmd)
    np.testing.assert_array_equal(xp[6:], cmd)
    g = np.array([0.01, -0.02, 0.005])
    got = loop.rhs(mode, xp, cmd, np.zeros(3), g)
    want = sysm.A[mode] @ x[:6] + sysm.B[mode] @ u + sysm.F[mode] @ (g + veh.hover_torque(mode))
    np.testing.assert_allclose(got[:6], want, rtol=1e-9, atol=1e-9)
    np.testing.assert_array_equal(got[6:], 0.0)  # no lag: the speeds stay at the command
