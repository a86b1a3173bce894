"""The campaign's compiled metrics pass (mjftc.analysis.metrics_kernel) against numpy's
batch_metrics, which defines the metrics: the same dictionary and the same bits, on kernel
records of the paper (diverged runs, flight computer, several record steps), of the 4-state
matrices plant, and on records with NaN and inf placed anywhere."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import matrices_scenario

from mjftc.analysis.chattering import chattering_metrics
from mjftc.analysis.metrics import batch_metrics
from mjftc.analysis.metrics_kernel import applies, kernel_batch_metrics
from mjftc.model.mode_information import ModeInformation
from mjftc.model.sensors import Sensors
from mjftc.scenario.assemble import build_problem
from mjftc.scenario.schema import resolve_scenario
from mjftc.sim.engine import simulate_problem


def _same(a, b, path="metrics"):
    """Every leaf of the two metric trees equal, bit for bit (NaN where NaN)."""
    if isinstance(a, dict):
        assert a.keys() == b.keys(), path
        for k in a:
            _same(a[k], b[k], f"{path}.{k}")
        return
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape and a.dtype == b.dtype, (path, a.shape, b.shape)
    assert np.array_equal(a, b, equal_nan=True), (path, np.nanmax(np.abs(a - b)))
    # and the same signs of zero
    assert np.array_equal(np.signbit(a), np.signbit(b)), path


def _both(res):
    assert applies(res)
    ka, kb = {}, {}
    a, b = batch_metrics(res, keep=ka), kernel_batch_metrics(res, keep=kb)
    _same(a, b)
    _same(ka, kb, "norms")
    return a


def _paper(**over):
    sc = resolve_scenario("paper").model_copy(deep=True)
    sc.simulation.horizon = 1.0
    for k, v in over.items():
        setattr(sc, k, v)
    return sc


@pytest.mark.parametrize("record_every", [1, 3, 10])
def test_paper_with_diverged_runs(record_every):
    """Some runs cross the divergence bound (NaN after it): settling times, finals, RMS
    over the finite part, the total variation up to the divergence."""
    sc = _paper()
    sc.simulation.divergence_bound = 3.7
    sc.randomize.x0_spread = [0.05, 0.05, 0.1, 0, 0, 0]
    res = simulate_problem(build_problem(sc), seed=5, runs=24, record_every=record_every,
                           engine="kernel")
    assert res.diverged.any() and not res.diverged.all()
    m = _both(res)
    # a record faster than 100 Hz resolves 50 Hz: the chattering share is computed
    hf = m["chattering"]["hf_share"]
    assert np.isfinite(hf).any() == (record_every < 10)


def test_paper_flight_computer_and_matrices_plant():
    pb = build_problem(_paper(sensors=Sensors(model="imu", delay_samples=2),
                              mode_information=ModeInformation(kind="delayed", delay=0.02)))
    _both(simulate_problem(pb, seed=2, runs=20, record_every=10, engine="kernel"))
    sc = matrices_scenario()
    sc.simulation.horizon = 2.0
    _both(simulate_problem(build_problem(sc), seed=4, runs=33, record_every=7,
                           engine="kernel"))


def test_non_finite_values_anywhere():
    """NaN and inf at arbitrary samples (not only a diverged run's tail), a run all NaN
    and a zero-length finite prefix: every metric as numpy's expressions define it."""
    pb = build_problem(_paper())
    res = simulate_problem(pb, seed=1, runs=12, record_every=10, engine="kernel")
    rng = np.random.default_rng(0)
    arrays = {}
    for name in ("x", "xhat", "g", "ghat", "u"):
        a = np.array(getattr(res, name).transpose(1, 2, 0), order="C")  # (time, c, runs)
        hit = rng.random(a.shape) < 0.01
        a[hit] = rng.choice([np.nan, np.inf, -np.inf], hit.sum())
        a[:, :, 3] = np.nan  # a run with no finite sample
        a[0, :, 4] = np.nan  # a run whose record ends at once
        a[5:, :, 5] = -0.0  # signed zeros
        arrays[name] = a.transpose(2, 0, 1)
    _both(dataclasses.replace(res, **arrays))


def test_other_records_are_left_to_numpy():
    """The numpy reference loop's record and the rotor vehicle's are not the kernel's
    layout (numpy sums them pairwise): applies() says so and the campaign measures them
    with batch_metrics."""
    pb = build_problem(_paper())
    assert not applies(simulate_problem(pb, seed=1, runs=3, engine="reference"))
    sc = resolve_scenario("qdrone-rotors").model_copy(deep=True)
    sc.simulation.horizon = 0.2
    res = simulate_problem(build_problem(sc), seed=1, runs=3, engine="kernel")
    assert not applies(res)
    with pytest.raises(ValueError, match="not a kernel record"):
        kernel_batch_metrics(res)


def test_chattering_sums_given_variations_as_its_own():
    """The (runs, inputs) variations handed over in another memory order (the compiled
    pass's) are summed over the inputs as chattering_metrics sums its own."""
    pb = build_problem(_paper())
    res = simulate_problem(pb, seed=1, runs=6, record_every=1, engine="kernel")
    own = chattering_metrics(res.t, res.u)
    tv = np.asfortranarray(own["iadu_per_s_per_input"])
    _same(own, chattering_metrics(res.t, res.u, tv=tv))
