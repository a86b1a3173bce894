"""The sampled-data engine against independent integrations (scipy expm, solve_ivp)."""

import numpy as np
import scipy.integrate
import scipy.linalg
from conftest import matrices_scenario

from mjftc.model.markov import ModePath
from mjftc.scenario.assemble import build_problem
from mjftc.sim.engine import simulate_problem


def _single_mode(**over):
    sc = matrices_scenario(markov={"generator": [[0.0]], "initial_mode": 1}, **over)
    A = sc.plant.A[0]
    B = sc.plant.B[0]
    sc.plant.A, sc.plant.B = [A], [B]
    return sc


def test_single_mode_linear_part_matches_matrix_exponential():
    sc = _single_mode()
    pb = build_problem(sc)
    res = simulate_problem(pb, seed=0)
    A, B = pb.system.A[0], pb.system.B[0]
    n, m = B.shape
    Ts = pb.Ts
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = scipy.linalg.expm(M * Ts)
    Ad, Bd = E[:n, :n], E[:n, n:]
    x = res.x[0]
    u = res.u[0]
    ref = np.empty_like(x)
    ref[0] = x[0]
    for k in range(len(x) - 1):
        ref[k + 1] = Ad @ ref[k] + Bd @ u[k]
    scale = np.max(np.abs(ref))
    assert np.max(np.abs(x - ref)) / scale < 1e-9


def _piecewise_reference(pb, res, switch_times, modes, breaks=()):
    """solve_ivp between samples, switch instants and signal breaks, u held from the record,
    exact f and g (each piece up to its break)."""
    sysm, sig = pb.system, pb.signals
    Ts, x = pb.Ts, res.x[0]
    ref = np.empty_like(x)
    ref[0] = x[0]
    for k in range(len(x) - 1):
        t0, t1 = k * Ts, (k + 1) * Ts
        inner = {s for s in (*switch_times, *breaks) if t0 < s < t1}
        cuts = [t0, *sorted(inner), t1]
        xk = ref[k]
        for a, b in zip(cuts[:-1], cuts[1:], strict=True):
            i = modes[np.searchsorted(switch_times, a, side="right") - 1]
            u = res.u[0, k]

            def rhs(t, z, i=i, u=u, b=b):
                f = sig.evaluate("f", [t], left=t >= b)[0]
                g = sig.evaluate("g", [t], left=t >= b)[0]
                return sysm.A[i] @ z + sysm.B[i] @ (u + f) + sysm.F[i] @ g

            sol = scipy.integrate.solve_ivp(rhs, (a, b), xk, rtol=1e-12, atol=1e-14,
                                            method="DOP853")
            xk = sol.y[:, -1]
        ref[k + 1] = xk
    return ref


def test_switching_with_signals_matches_solve_ivp_piecewise():
    sc = matrices_scenario(channels={"g": ["0.3*sin(3*t)", "0.1"], "f": ["0.2*cos(2*t)", "0"]},
                           simulation={"horizon": 0.6, "control_rate": 100.0, "substeps": 8})
    pb = build_problem(sc)
    sw = np.array([0.0, 0.1234, 0.3, 0.4567])  # 0.3 falls exactly on a sample
    md = np.array([0, 1, 0, 1])
    path = ModePath(sw, md, pb.horizon)
    res = simulate_problem(pb, seed=0, paths=[path])
    np.testing.assert_array_equal(res.mode[0], path.mode_at(res.t))
    ref = _piecewise_reference(pb, res, sw, md)
    err = np.max(np.abs(res.x[0] - ref)) / np.max(np.abs(ref))
    assert err < 1e-8, err


def test_step_signals_match_solve_ivp_on_and_between_samples():
    """Faults that jump on a sample (0.2 s) and between samples (0.2537 s, 0.41 s in f): each
    integration step sees the piece of its own interval (its end: the left limit), so the
    engine matches solve_ivp integrated piece by piece to RK4 accuracy. (Taking the next
    piece in a step's last RK4 stage, as before, is an error of order Ts |jump| / 6.)"""
    sc = matrices_scenario(
        markov={"generator": [[0.0]], "initial_mode": 1},
        signals={"s1": [{"until": 0.2, "expr": "0"}, {"expr": "1.5"}],
                 "s2": [{"until": 0.2537, "expr": "0.5*t"}, {"expr": "-1"}],
                 "s3": [{"until": 0.41, "expr": "0"}, {"expr": "2*cos(t)"}]},
        channels={"g": ["s1", "s2"], "f": ["s3", "0"]},
        simulation={"horizon": 0.6, "control_rate": 100.0, "substeps": 8})
    sc.plant.A, sc.plant.B = [sc.plant.A[0]], [sc.plant.B[0]]
    pb = build_problem(sc)
    np.testing.assert_array_equal(pb.signals.breaks(), [0.2, 0.2537, 0.41])
    path = ModePath(np.zeros(1), np.zeros(1, int), pb.horizon)
    res = simulate_problem(pb, seed=0, paths=[path])
    ref = _piecewise_reference(pb, res, [0.0], [0], breaks=pb.signals.breaks())
    assert np.max(np.abs(res.x[0] - ref)) < 1e-10


def test_batch_of_one_equals_member_of_batch(paper):
    pb = build_problem(paper.model_copy(update={}))
    one = simulate_problem(pb, seed=4, runs=[3])
    many = simulate_problem(pb, seed=4, runs=range(70))  # spans two blocks of lanes
    for name in ("x", "xhat", "ghat", "u", "mode"):
        np.testing.assert_array_equal(getattr(one, name)[0], getattr(many, name)[3])


def test_divergence_is_flagged_with_time_state_and_partial_record():
    sc = matrices_scenario(controller={"law": "pd", "kp": 9.0, "kd": 6.0},
                           simulation={"horizon": 2.0, "divergence_bound": 5.0},
                           channels={"g": ["40*t", "0"], "f": ["0", "0"]})
    sc.observer.poles = [-40.0, -45, -50, -55, -1.0, -1.2]
    pb = build_problem(sc)
    res = simulate_problem(pb, seed=0)
    assert res.diverged[0]
    k = res.div_step[0]
    assert 0 < k < pb.nsteps
    assert np.all(np.isfinite(res.x[0, :k]))
    assert np.all(np.isnan(res.x[0, k:]))
    assert "diverged at t =" in res.divergence_message(0)


def test_memoised_inputs_follow_changed_gains():
    """The engine caches the observer's discretisation by content: gains changed in place
    give the result of a problem built with those gains, never the cached one."""
    sc = matrices_scenario()
    pb = build_problem(sc)
    before = simulate_problem(pb, seed=2, runs=3)
    pb.gains.L[...] *= 1.7
    after = simulate_problem(pb, seed=2, runs=3)
    fresh = build_problem(sc)
    fresh.gains.L[...] *= 1.7
    ref = simulate_problem(fresh, seed=2, runs=3)
    assert not np.array_equal(before.xhat, after.xhat)
    np.testing.assert_array_equal(after.xhat, ref.xhat)
    np.testing.assert_array_equal(after.x, ref.x)


def test_runs_of_the_padded_last_block_equal_runs_alone(paper):
    """70 runs: the last block of LANES = 16 lanes holds runs 64-69 and 10 padding lanes
    (copies of run 69, never stored). Each of its runs equals the run simulated alone (a
    block of one run and 15 copies), bit for bit: alone, a run takes the fused branch of the
    kernel at every step without a switch of its own; in the batch, its block takes the
    generic branch whenever any of its lanes switches."""
    pb = build_problem(paper.model_copy(update={}))
    many = simulate_problem(pb, seed=4, runs=range(70), record_every=5)
    assert sum(p.n_switches for p in many.paths[64:]) > 0
    for q in (64, 67, 69):
        one = simulate_problem(pb, seed=4, runs=[q], record_every=5)
        for name in ("x", "xhat", "g", "ghat", "u", "mode", "diverged", "div_step"):
            np.testing.assert_array_equal(getattr(one, name)[0], getattr(many, name)[q])


def test_reused_record_buffers_never_overwrite_a_live_result():
    """The engine reuses the record buffers of a thread's earlier call only when nothing
    refers to them: a result (or a view of it) kept by the caller stays as it was."""
    pb = build_problem(matrices_scenario())
    first = simulate_problem(pb, seed=1, runs=5)
    kept = first.x.copy()
    view = first.xhat[2]
    kept_view = view.copy()
    del first
    second = simulate_problem(pb, seed=2, runs=5)  # same shapes, other runs
    third = simulate_problem(pb, seed=3, runs=5)
    assert not np.array_equal(second.x, third.x)
    np.testing.assert_array_equal(view, kept_view)
    again = simulate_problem(pb, seed=1, runs=5)
    np.testing.assert_array_equal(again.x, kept)
