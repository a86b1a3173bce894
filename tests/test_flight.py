"""FlightComputer (the numpy observer + controller) against the compiled kernel and against
a user's own loop with scipy integrating the plant between samples."""

import numpy as np
import pandas as pd
import pytest
import scipy.integrate
from conftest import matrices_scenario

import mjftc
from mjftc.api import prepare
from mjftc.errors import UsageError
from mjftc.sim.engine import simulate_problem
from mjftc.sim.reference import reference_run


def randomised_matrices(seed=7):
    """The 2-mode matrices scenario of conftest with its mode-dependent entries scaled at
    random (the same zero pattern, so the same compiled kernel), the NFTSM with chi > 0, a
    fault with a break between samples, a per-run random amplitude, a random initial mode."""
    rng = np.random.default_rng(seed)
    base = matrices_scenario()
    A, B = np.array(base.plant.A, float), np.array(base.plant.B, float)
    A[:, 2:] *= 1 + 0.5 * rng.random(A[:, 2:].shape)
    B[:, 2:] *= 1 + 0.5 * rng.random(B[:, 2:].shape)
    return matrices_scenario(
        plant={"A": A.tolist(), "B": B.tolist()},
        markov={"generator": [[-2.5, 2.5], [1.5, -1.5]], "initial_mode": 2},
        controller={"law": "nftsm", "k2": 10.0, "chi": 0.3},
        parameters={"amp": 0.5},
        signals={"d": [{"until": 0.3037, "expr": "0"}, {"expr": "amp*sin(3*t)"}]},
        channels={"g": ["d", "0.2"], "f": ["0.1*cos(t)", "0"]},
        randomize={"initial_mode": "stationary", "x0_spread": [0.1, 0.1, 0.0, 0.0],
                   "parameters": {"amp": {"dist": "uniform", "low": 0.2, "high": 0.8}}},
        simulation={"horizon": 1.5, "control_rate": 200.0, "substeps": 3, "seed": 11})


def _worst(res, q, ref):
    return max(np.max(np.abs(getattr(res, k)[q] - getattr(ref, k)))
               for k in ("x", "xhat", "g", "ghat", "u"))


@pytest.mark.parametrize("which", ["paper", "matrices"])
def test_kernel_equals_numpy_reference_loop(which):
    """The compiled kernel and the plain numpy loop (FlightComputer + RK4 written out) agree
    to 1e-9 on every recorded quantity, with mode switches, signal breaks on and between
    samples and (matrices) per-run parameters in the signals."""
    sc, pb = (prepare("paper", horizon=2.5, seed=4) if which == "paper"
              else prepare(randomised_matrices()))
    seed = sc.simulation.seed
    res = simulate_problem(pb, seed=seed, runs=3)
    assert sum(p.n_switches for p in res.paths) > 0
    for q in range(3):
        ref = reference_run(pb, seed, q)
        np.testing.assert_array_equal(res.mode[q], ref.mode)
        assert _worst(res, q, ref) < 1e-9


def test_step_reproduces_trajectory_csv_rows(tmp_path):
    """fc.step(t_k, y_k, mode_k) with y_k = C x(t_k) from trajectory.csv gives that row's u,
    and fc.xhat, fc.ghat that row's estimates."""
    res = mjftc.simulate("paper", seed=2, horizon=2.2)
    res.to_pandas().to_csv(tmp_path / "t.csv", index=False)
    df = pd.read_csv(tmp_path / "t.csv")
    sysm = res.problem.system
    cols = {k: [c for c in df.columns if c.startswith(k + ":")] for k in ("x", "xhat", "ghat", "u")}
    fc = mjftc.FlightComputer("paper")
    fc.reset()
    worst = 0.0
    for k in range(len(df)):
        row = df.iloc[k]
        mode = int(row["mode"])
        u = fc.step(row["t"], sysm.C[mode - 1] @ row[cols["x"]].to_numpy(float), mode)
        for got, key in ((u, "u"), (fc.xhat, "xhat"), (fc.ghat, "ghat")):
            worst = max(worst, np.max(np.abs(got - row[cols[key]].to_numpy(float))))
    assert worst < 1e-9, worst


def _user_loop(sc, run=0):
    """What a user writes: the FlightComputer, and the plant integrated by solve_ivp between
    samples, split at the mode switches and at the signals' breaks."""
    sc, pb = prepare(sc)
    seed = sc.simulation.seed
    _, x0, prm, path = pb.draw_run(seed, run)
    sysm, sig, Ts = pb.system, pb.signals, pb.Ts
    fc = mjftc.FlightComputer(sc, params=prm)
    fc.reset()
    cuts_all = np.unique(np.concatenate([path.times[1:], sig.breaks()]))
    x, xs, us = np.array(x0, float), [], []
    for k in range(pb.nsteps + 1):
        t = k * Ts
        i = int(path.mode_at(t))
        u = fc.step(t, sysm.C[i] @ x, i + 1)
        xs.append(x)
        us.append(u)
        inner = cuts_all[(cuts_all > t) & (cuts_all < t + Ts)]
        for a, b in zip([t, *inner], [*inner, t + Ts], strict=True):
            j = int(path.mode_at(a))

            def rhs(tt, z, j=j, u=u):
                f = sig.evaluate("f", [tt], prm, left=True)[0]
                g = sig.evaluate("g", [tt], prm, left=True)[0]
                return sysm.A[j] @ z + sysm.B[j] @ (u + f) + sysm.F[j] @ g

            x = scipy.integrate.solve_ivp(rhs, (a, b), x, method="DOP853", rtol=1e-12,
                                          atol=1e-13).y[:, -1]
    return np.array(xs), np.array(us), pb


@pytest.mark.parametrize("which", ["paper", "matrices"])
def test_users_loop_with_scipy_reproduces_simulate(which):
    """The same closed loop with the plant integrated by scipy (DOP853, rtol 1e-12) instead
    of the engine's RK4: the difference is RK4's error (measured 3.6e-11 in x, 1.3e-10 in u
    on the paper, 6e-12 and 4.4e-10 on the matrices scenario). Before steps were split at
    signal breaks, the paper's fault jump at 0.5 s alone gave 7e-3 rad/s."""
    sc = (prepare("paper", horizon=2.5, seed=5)[0] if which == "paper"
          else randomised_matrices(seed=3))
    xs, us, pb = _user_loop(sc)
    res = simulate_problem(pb, seed=sc.simulation.seed)
    assert np.max(np.abs(res.x[0] - xs)) < 1e-9
    assert np.max(np.abs(res.u[0] - us)) < 1e-8


def test_observer_and_controller_alone_compose_to_step():
    """fc.observer.correct / predict and fc.controller.step, called by hand, give fc.step."""
    fc, parts = mjftc.FlightComputer("paper"), mjftc.FlightComputer("paper")
    rng = np.random.default_rng(0)
    for k in range(5):
        y = rng.normal(size=6) * 0.1
        u = fc.step(k * fc.Ts, y, 2)
        xh, gh = parts.observer.correct(y, 1)
        f = parts.known_input(k * fc.Ts)
        u2 = parts.controller.step(xh, gh, 1, f)
        parts.observer.predict(u2 + f)
        np.testing.assert_array_equal(u, u2)


@pytest.mark.parametrize("mode,y,words", [
    (0, np.zeros(6), r"mode = 0: must be an integer in 1\.\.4"),
    (5, np.zeros(6), r"mode = 5"),
    (1.0, np.zeros(6), r"mode = 1\.0"),
    (True, np.zeros(6), r"mode = True"),
    (1, np.zeros(5), r"y: 5 values .* p = 6 components"),
    (1, np.zeros((6, 1)), r"y: 6 values of shape \(6, 1\)"),
])
def test_step_rejects_bad_input(mode, y, words):
    fc = mjftc.FlightComputer("paper")
    with pytest.raises(UsageError, match=words):
        fc.step(0.0, y, mode)


@pytest.mark.parametrize("law", ["nftsm", "ntsm", "smc", "pd"])
def test_nonzero_set_point_every_law(law):
    """With x1_d != 0 the kernel equals the numpy loop (1e-9), and the tracked states settle
    at the set-point, not at its mirror image (a sign error in z1 = x1 - x_d would put them
    at -x_d or diverge)."""
    xd = [0.1, -0.05]
    # at 1 kHz, as the paper. (At 200 Hz the terminal laws with epsilon = 30 chatter on the
    # surface once z1 is about 1e-5: a sampled sliding mode in which differences of rounding
    # between the kernel's log/exp and numpy's power grow to 1e-2 in u, both loops staying
    # within 2e-4 of each other in x; with epsilon = 10 they agree to 7e-13 there too.)
    ctrl = {"law": "pd", "kp": 9.0, "kd": 6.0} if law == "pd" else {"law": law}
    sc = matrices_scenario(controller=ctrl, reference={"x1": xd},
                           simulation={"horizon": 4.0, "control_rate": 1000.0, "substeps": 1})
    sc, pb = prepare(sc)
    res = simulate_problem(pb, seed=1, runs=1)
    ref = reference_run(pb, 1, 0)
    assert _worst(res, 0, ref) < 1e-9
    np.testing.assert_allclose(res.x[0, -1, :2], xd, atol=0.01)
