"""The compiled kernel of the rotor vehicle against the numpy reference loop it must equal
(to ~1e-9, the engine tests' standard: the same equations summed in another order), with
every realistic-flight option (IMU noise and bias from the counter-based draws, a
measurement delay, delayed and unknown mode information, 250 Hz), the counter-based draws
of numba against numpy's, runs independent of the batch they run in, and the believed mode
switching exactly ``delay`` after the chain (against ``ModePath.mode_at`` of t - delay).
One compiled structure for the whole file (qdrone-rotors; values are data), short horizons."""

import math

import numpy as np
import pytest

from mjftc.api import prepare
from mjftc.model.markov import ModePath
from mjftc.model.sensors import counter_key, counter_normals
from mjftc.scenario.schema import resolve_scenario, scenario_dict, scenario_from_dict
from mjftc.sim.engine import simulate_problem
from mjftc.sim.reference import reference_run


def _problem(**sections):
    d = scenario_dict(resolve_scenario("qdrone-rotors"))
    for k, v in sections.items():
        d[k] = {**d[k], **v}
    return prepare(scenario_from_dict(d, "test"))[1]


#: a path with switches inside intervals at 1 kHz and 250 Hz (and a rotor-2 mode)
PATH = ModePath(np.array([0.0, 0.1234, 0.3107, 0.4501]), np.array([0, 1, 2, 3]), 0.6)


def _assert_kernel_is_reference(pb, res, q, ref, tol=1e-9):
    n = pb.system.n
    xk = np.concatenate([res.x[q], res.plant["x"][q]], axis=1)
    # relative to each state's scale (rotor speeds are about 740 rad/s)
    scale = np.maximum(np.max(np.abs(ref.x), axis=0), 1.0)
    assert np.max(np.abs(xk - ref.x) / scale) < tol
    for name in ("xhat", "ghat", "u", "g"):
        want = getattr(ref, name)
        assert np.max(np.abs(getattr(res, name)[q] - want)) < tol * max(1.0, np.abs(want).max())
    assert np.max(np.abs(res.plant["command"][q] - ref.command)) < tol * 1000.0
    np.testing.assert_array_equal(res.mode[q], ref.mode)
    np.testing.assert_array_equal(res.plant["believed"][q], ref.believed)
    np.testing.assert_array_equal(res.plant["saturated"][q], ref.saturated)
    assert res.x.shape[2] == n


@pytest.mark.parametrize("case", [
    {},  # qdrone-rotors: IMU, mode 50 ms late, 1 kHz
    {"mode_information": {"kind": "unknown", "delay": 0.0},
     "sensors": {"delay_samples": 3}},
    {"mode_information": {"kind": "known", "delay": 0.0}, "sensors": {"model": "ideal"},
     "simulation": {"control_rate": 250.0, "substeps": 2}},
    # the robustness study's switches, and its extended-state observer
    {"plant": {"motor_lag": False, "saturation": False, "rigid_body": "linear"},
     "observer": {"law": "eso", "bandwidth": 40.0, "zeta": 0.0}},
    {"plant": {"saturation": False}, "observer": {"law": "conventional"}},
])
def test_kernel_equals_reference_loop(case):
    """On a given path with switches inside control intervals, and on the run's own drawn
    path (seed 1, run 2), every recorded array of the kernel equals reference_run's."""
    sim = {"horizon": 0.6, **case.get("simulation", {})}
    pb = _problem(**{**case, "simulation": sim})
    res = simulate_problem(pb, seed=1, runs=[0, 2], paths=None, engine="kernel")
    assert res.engine == "kernel"
    for q, run in enumerate((0, 2)):
        _assert_kernel_is_reference(pb, res, q, reference_run(pb, 1, run))
    res = simulate_problem(pb, seed=1, runs=[5], paths=[PATH], engine="kernel")
    _assert_kernel_is_reference(pb, res, 0, reference_run(pb, 1, 5, path=PATH))


def test_counter_draws_numba_equal_numpy():
    """The kernel's normals (rotor_helpers._normals9) are numpy's counter_normals, sample
    by sample (the same uint64 arithmetic; log, cos, sin of two libraries: 1e-14)."""
    from mjftc.sim.kernel.rotor_helpers import _key, _normals9

    for seed, run in ((1, 0), (7, 12345), (2**40 + 3, 9)):
        key = np.uint64(_key(seed, run))  # a Python int outside numba
        assert int(key) == int(counter_key(seed, run))
        want = counter_normals(seed, run, 200)
        out = np.empty(10)
        for k in (0, 1, 17, 199):
            _normals9(key, k, out)
            np.testing.assert_allclose(out[:9], want[k], rtol=1e-14, atol=1e-14)
    z = counter_normals(3, 1, 20000).ravel()  # 1.8e5 normals: mean, std within 5 s.e.
    assert abs(z.mean()) < 5 / math.sqrt(z.size)
    assert abs(z.std() - 1.0) < 5 / math.sqrt(2 * z.size)


def test_a_run_does_not_depend_on_its_batch():
    """Run 3 alone and inside a batch of 9 (sensors on, switches): the same bits."""
    pb = _problem(simulation={"horizon": 0.3})
    alone = simulate_problem(pb, seed=4, runs=[3], engine="kernel")
    batch = simulate_problem(pb, seed=4, runs=np.arange(9), engine="kernel")
    for name in ("x", "xhat", "ghat", "u"):
        np.testing.assert_array_equal(getattr(alone, name)[0], getattr(batch, name)[3])
    np.testing.assert_array_equal(alone.plant["x"][0], batch.plant["x"][3])


def test_believed_mode_is_the_chain_delay_late_and_unknown_never_switches():
    """The kernel's believed mode at t_k is r(t_k - delay) (r(0) before delay), from
    ModePath.mode_at; unknown is mode 1 at every sample."""
    for delay in (0.02, 0.1):
        pb = _problem(mode_information={"kind": "delayed", "delay": delay},
                      simulation={"horizon": 0.6})
        res = simulate_problem(pb, seed=1, runs=[0], paths=[PATH], engine="kernel")
        t = res.t
        want = PATH.mode_at(np.maximum(t - delay, 0.0))
        np.testing.assert_array_equal(res.plant["believed"][0], want)
        np.testing.assert_array_equal(res.mode[0], PATH.mode_at(t))
    pb = _problem(mode_information={"kind": "unknown", "delay": 0.0},
                  simulation={"horizon": 0.6})
    res = simulate_problem(pb, seed=1, runs=[0], paths=[PATH], engine="kernel")
    assert np.all(res.plant["believed"] == 0) and res.mode[0].max() == 3


def test_vectorisable_sincos_and_draws_equal_libm_and_numpy():
    """The lane kernel's sin/cos (plain arithmetic, rotor_helpers._sincos) within 2 ulp of
    numpy's over [-20, 20] rad, and its Box-Muller pair (_normal_pair: _slog, _sincos)
    equal to numpy's counter_normals to 1e-14."""
    import numba

    from mjftc.sim.kernel.rotor_helpers import _key, _normal_pair, _sincos

    @numba.njit
    def both(xs):
        out = np.empty((2, xs.size))
        for i in range(xs.size):
            out[0, i], out[1, i] = _sincos(xs[i])
        return out

    xs = np.concatenate([np.linspace(-20.0, 20.0, 40001), [0.0, 1e-300, math.pi / 4,
                                                             math.pi / 2, math.pi]])
    sc = both(xs)
    np.testing.assert_allclose(sc[0], np.sin(xs), rtol=0, atol=2.3e-16)
    np.testing.assert_allclose(sc[1], np.cos(xs), rtol=0, atol=2.3e-16)

    @numba.njit
    def pairs(key, count):
        out = np.empty(2 * count)
        for c in range(count):
            out[2 * c], out[2 * c + 1] = _normal_pair(key, np.uint64(c))
        return out

    got = pairs(np.uint64(_key(9, 4)), 50).reshape(10, 10)[:, :9]
    np.testing.assert_allclose(got, counter_normals(9, 4, 10), rtol=1e-14, atol=1e-14)
