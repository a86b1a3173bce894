"""The python-control bridge (mjftc.integrations.control) against mjftc's own simulation."""

import os
import subprocess
import sys
from pathlib import Path

import control as ct
import numpy as np
import pytest
from conftest import matrices_scenario

import mjftc
from mjftc.errors import ScenarioError, UsageError
from mjftc.flight import FlightComputer
from mjftc.integrations.control import flight_computer_x0, scenario_from_control
from mjftc.model.markov import ModePath
from mjftc.scenario.assemble import build_problem
from mjftc.sim.engine import simulate_problem

ROOT = Path(__file__).resolve().parents[1]


def _frozen(**over):
    """The conftest plant with all rates zero, started (and staying) in mode 2; nonzero
    initial estimates so the first-sample rule of the observer matters."""
    return matrices_scenario(markov={"generator": [[0.0, 0.0], [0.0, 0.0]], "initial_mode": 2},
                             initial={"x": [0.3, -0.2, 0.1, 0.0], "xhat": [0.1, 0.0, 0.0, 0.05],
                                      "ghat": [0.2, -0.1]}, **over)


def test_closed_loop_in_python_control_matches_simulate():
    """c2d(plant, 'zoh') + fc.to_iosys() under control.input_output_response = mjftc.simulate.

    Mode frozen (mode 2), no f, no g. mjftc integrates the plant with RK4, 4 substeps of
    h = 1.25 ms at 200 Hz; the plant's and the closed loop's |eigenvalues| are below 4 1/s, so
    |lambda| h < 5e-3 and RK4's local error ~ (|lambda| h)^5 / 120 < 3e-14 relative per step:
    over the 200 steps, far below the 1e-9 asserted. c2d's 'zoh' is the exact sampled plant
    (matrix exponential)."""
    sc = _frozen()
    res = mjftc.simulate(sc)
    assert np.all(res.mode[0] == 1)
    fc = FlightComputer(sc)
    sysm, i = fc.system, 1
    plant = ct.c2d(ct.ss(sysm.A[i], sysm.B[i], sysm.C[i], 0), fc.Ts, "zoh")
    fcs = fc.to_iosys()
    loop = ct.interconnect([plant, fcs], inputs=["mode"],
                           outputs=list(plant.output_labels) + list(fcs.output_labels))
    n = sysm.n
    assert loop.nstates == n + n + sysm.r + 1
    x0 = np.concatenate([res.x[0, 0], flight_computer_x0(fc)])
    resp = ct.input_output_response(loop, res.t, np.full((1, len(res.t)), 2.0), x0,
                                    return_x=True)
    x, u = resp.states[:n].T, resp.outputs[n:].T
    xhat = resp.states[n:2 * n].T
    dx = np.max(np.abs(x - res.x[0]))
    du = np.max(np.abs(u - res.u[0]))
    dxh = np.max(np.abs(xhat - res.xhat[0]))
    print(f"closed loop: max|dx| = {dx:.3g}, max|du| = {du:.3g}, max|dxhat| = {dxh:.3g}")
    assert np.max(np.abs(res.u[0])) > 0.1  # the loop does something
    assert dx < 1e-9 and du < 1e-9 and dxh < 1e-9
    np.testing.assert_allclose(resp.outputs[:n].T, res.x[0], rtol=0, atol=1e-9)  # C = I


def _switching_run():
    """The conftest plant with f and g signals and a given mode path (switches between
    samples and one on a sample), as the engine tests use."""
    sc = matrices_scenario(channels={"g": ["0.3*sin(3*t)", "0.1"], "f": ["0.2*cos(2*t)", "0"]},
                           initial={"ghat": [0.05, -0.02]},
                           simulation={"horizon": 0.6, "control_rate": 100.0, "substeps": 8})
    pb = build_problem(sc)
    sw = np.array([0.0, 0.1234, 0.3, 0.4567])
    path = ModePath(sw, np.array([0, 1, 0, 1]), pb.horizon)
    res = simulate_problem(pb, seed=0, paths=[path])
    return sc, res


def test_iosys_fed_the_recorded_measurements_reproduces_the_kernel():
    """The flight computer alone, fed y_k = C_i x_k and the mode of an mjftc run with mode
    switches, f(t) and g(t): its u and its state's xhat are the run's (compiled kernel)."""
    sc, res = _switching_run()
    fc = FlightComputer(sc)
    C = fc.system.C
    md = res.mode[0]
    assert len(set(md.tolist())) == 2
    y = np.stack([C[i] @ x for i, x in zip(md, res.x[0], strict=True)])
    U = np.vstack([y.T, (md + 1.0)[None]])
    resp = ct.input_output_response(fc.to_iosys(), res.t, U, flight_computer_x0(fc),
                                    return_x=True)
    n = fc.system.n
    du = np.max(np.abs(resp.outputs.T - res.u[0]))
    dxh = np.max(np.abs(resp.states[:n].T - res.xhat[0]))
    print(f"fed run: max|du| = {du:.3g}, max|dxhat| = {dxh:.3g}")
    assert du < 1e-9 and dxh < 1e-9


def test_iosys_equals_fc_step_bit_for_bit():
    """Same numpy arithmetic as FlightComputer.step (observer correct/predict, first sample,
    known input f): equal to the last bit, and fc itself is left untouched."""
    sc, res = _switching_run()
    fc = FlightComputer(sc)
    C, md = fc.system.C, res.mode[0]
    y = np.stack([C[i] @ x for i, x in zip(md, res.x[0], strict=True)])
    sys_ = fc.to_iosys()
    resp = ct.input_output_response(sys_, res.t, np.vstack([y.T, (md + 1.0)[None]]),
                                    flight_computer_x0(fc), return_x=True)
    fc.reset()
    ref = np.stack([fc.step(t, yk, int(i) + 1) for t, yk, i in zip(res.t, y, md, strict=True)])
    np.testing.assert_array_equal(resp.outputs.T, ref)
    # the flag matters: without it eta_0 = ghat_0 is used as is and ghat_0 is not the given one
    x0 = flight_computer_x0(fc)
    x0[-1] = 0.0
    bad = ct.input_output_response(sys_, res.t[:2], np.vstack([y[:2].T, (md[:2] + 1.0)[None]]),
                                   x0)
    assert np.max(np.abs(bad.outputs[:, 0] - ref[0])) > 1e-3


def test_to_iosys_signature():
    fc = FlightComputer(_frozen())
    s = fc.to_iosys(name="fcx")
    p, m = fc.system.p, fc.system.m
    assert isinstance(s, ct.NonlinearIOSystem)
    assert s.dt == fc.Ts and s.ninputs == p + 1 and s.noutputs == m
    assert s.input_labels == [f"y[{a}]" for a in range(p)] + ["mode"]
    assert s.output_labels == [f"u[{j}]" for j in range(m)]
    assert s.nstates == fc.system.n + fc.system.r + 1 and s.name == "fcx"
    np.testing.assert_array_equal(flight_computer_x0(fc), [0.1, 0, 0, 0.05, 0.2, -0.1, 1.0])


def test_mode_input_out_of_range_is_a_usage_error():
    fc = FlightComputer(_frozen())
    U = np.vstack([np.zeros((4, 3)), np.full((1, 3), 3.0)])
    with pytest.raises(UsageError, match=r"input 'mode' = 3.0 at t = 0 s: must hold a mode 1..2"):
        ct.input_output_response(fc.to_iosys(), np.arange(3) * fc.Ts, U, flight_computer_x0(fc))


# --------------------------------------------------------------------------- scenario_from_control
A1 = [[0, 0, 1, 0], [0, 0, 0, 1], [-4, 0, -0.4, 0], [0, -9, 0, -0.6]]
A2 = [[0, 0, 1, 0], [0, 0, 0, 1], [-1, 0.5, -0.2, 0], [0, -2, 0, -0.1]]
B1 = [[0, 0], [0, 0], [2, 0], [0, 3]]
B2 = [[0, 0], [0, 0], [1, 0], [0.5, 1.5]]
C2 = [[1, 0, 0, 0], [0, 1, 0, 0]]
F1 = [[0, 0], [0, 0], [1, 0], [0, 1]]
F2 = [[0, 0], [0, 0], [0.5, 0], [0, 2]]
GEN = [[-2.0, 2.0], [3.0, -3.0]]
NAMES = dict(states=["a", "b", "va", "vb"], inputs=["ua", "ub"])


def _plants(**kw):
    return [ct.ss(A1, B1, C2, 0, **kw), ct.ss(A2, B2, C2, 0, **kw)]


def test_round_trip_per_mode_matrices_and_names():
    sc = scenario_from_control(_plants(**NAMES), GEN, [F1, F2],
                               controller={"law": "pd", "kp": 9.0, "kd": 6.0},
                               simulation={"horizon": 0.2}, plant={"units": ["m"] * 4},
                               markov={"initial_mode": 2}, name="rt")
    sysm = build_problem(sc).system
    np.testing.assert_array_equal(sysm.A, [A1, A2])
    np.testing.assert_array_equal(sysm.B, [B1, B2])
    np.testing.assert_array_equal(sysm.C, [C2, C2])
    np.testing.assert_array_equal(sysm.F, [F1, F2])
    np.testing.assert_array_equal(sysm.generator.Pi, GEN)
    assert sysm.state_names == ("a", "b", "va", "vb") and sysm.state_units == ("m",) * 4
    assert sysm.input_names == ("ua", "ub")
    assert sc.name == "rt" and sc.markov.initial_mode == 2 and sc.controller.law == "pd"
    assert sc.initial.x == [0.0] * 4
    # the flight computer's outputs take the plant's input names: the loop connects by name
    assert FlightComputer(sc).to_iosys().output_labels == ["ua", "ub"]


def test_one_system_and_one_F_for_all_modes_unnamed():
    sc = scenario_from_control(ct.ss(A1, B1, C2, 0), GEN, F1)
    sysm = build_problem(sc).system
    np.testing.assert_array_equal(sysm.A, [A1, A1])
    np.testing.assert_array_equal(sysm.F, [F1, F1])
    assert sysm.state_names == ("x1", "x2", "x3", "x4")  # python-control's x[i]: not carried
    assert sc.plant.states is None and sc.plant.inputs is None


BAD = [
    ("feedthrough", lambda: ([ct.ss(A1, B1, C2, 0), ct.ss(A2, B2, C2, [[0, 1], [0, 0]])], GEN, F1),
     r"^mode 2: D must be zero \(the plant model has no feedthrough\)$"),
    ("discrete", lambda: ([ct.ss(A1, B1, C2, 0), ct.ss(A2, B2, C2, 0, 0.01)], GEN, F1),
     r"^mode 2: dt = 0.01, a discrete-time system; give the continuous-time plant \(dt = 0\)"),
    ("sizes", lambda: ([ct.ss(A1, B1, C2, 0), ct.ss(A2, B2, np.eye(4), 0)], GEN, F1),
     r"^mode 2: 4 states, 2 inputs, 4 outputs, but mode 1 has 4, 2, 2; every mode needs"),
    ("F rows", lambda: (_plants(), GEN, F1[:3]),
     r"^F: 3 rows, but the plant has n = 4 states; give F with one row per state$"),
    ("F count", lambda: (_plants(), GEN, [F1, F2, F1]),
     r"^F: shape \(3, 4, 2\); give one n x r matrix for all modes or a list of 2"),
    ("count", lambda: (_plants(), [[-1.0, 0.5, 0.5], [0, 0, 0], [0, 0, 0]], F1),
     r"^systems: 2 StateSpace systems for the generator's 3 modes; give one per mode"),
    ("transfer function", lambda: ([ct.ss(A1, B1, C2, 0), ct.tf([1], [1, 1])], GEN, F1),
     r"^mode 2: a TransferFunction, not a control.StateSpace \(convert it with control.ss"),
    ("not a system", lambda: ([ct.ss(A1, B1, C2, 0), np.eye(4)], GEN, F1),
     r"^mode 2: a ndarray, not a control.StateSpace$"),
    ("not a list", lambda: ({"A": A1}, GEN, F1),
     r"^systems: a dict; give a control.StateSpace or a list of them, one per mode$"),
    ("generator", lambda: (_plants(), [[-2.0, 1.0], [3.0, -3.0]], F1),
     r"^generator: row 1 sums to "),  # the value: markov.Generator's wording
    ("names", lambda: ([ct.ss(A1, B1, C2, 0, **NAMES),
                        ct.ss(A2, B2, C2, 0, states=["p", "q", "r", "s"])], GEN, F1),
     r"^mode 2: state names \['p', 'q', 'r', 's'\] differ from mode 1's"),
]


@pytest.mark.parametrize("make, pattern", [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_input_is_one_clear_scenario_error(make, pattern):
    with pytest.raises(ScenarioError, match=pattern) as info:
        scenario_from_control(*make())
    assert "\n" not in str(info.value)


def test_sections_that_clash_with_the_arguments_and_the_schema_path():
    with pytest.raises(ScenarioError, match=r"^plant.A: given by the arguments of "
                       r"scenario_from_control; drop it from plant=$"):
        scenario_from_control(_plants(), GEN, F1, plant={"A": A1})
    with pytest.raises(ScenarioError, match=r"^scenario_from_control: unknown key 'simulation."
                       r"horizn'; did you mean 'horizon'\?"):
        scenario_from_control(_plants(), GEN, F1, simulation={"horizn": 1.0})


def test_missing_python_control_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "control", None)  # import control -> ImportError
    with pytest.raises(UsageError, match=r"pip install 'mjftc\[control\]'"):
        scenario_from_control(_plants(), GEN, F1)


def test_example_runs_headless():
    out = subprocess.run([sys.executable, str(ROOT / "examples" / "python_control_loop.py")],
                         capture_output=True, text=True, timeout=120, check=True,
                         env={**os.environ, "MPLBACKEND": "Agg"})  # the tests' design cache
    assert "101 samples" not in out.stdout and "201 samples to t = 1.000 s" in out.stdout
    assert "outputs ['ua', 'ub']" in out.stdout
