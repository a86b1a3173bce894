"""The resource estimate (mjftc.sim.budget) against what a simulation really allocates, and
its refusals: an upper bound of the arrays of a SimResult (their nbytes, numpy's count),
within a small factor of it; refused above the machine's memory with the numbers."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from test_bad_input_catalogue import BASE

from mjftc.errors import ScenarioError
from mjftc.scenario.assemble import build_problem
from mjftc.scenario.schema import scenario_from_dict
from mjftc.sim import budget
from mjftc.sim.engine import simulate_problem


def _problem(**sim):
    doc = copy.deepcopy(BASE)
    doc["simulation"].update(sim)
    return build_problem(scenario_from_dict(doc, "base"))


@pytest.mark.parametrize("runs, record_every", [(3, 1), (8, 10)])
def test_estimate_bounds_the_result_arrays(runs, record_every):
    pb = _problem(horizon=0.5)
    res = simulate_problem(pb, seed=1, runs=runs, record_every=record_every, engine="kernel")
    arrays = sum(a.nbytes for a in (res.t, res.mode, res.x, res.xhat, res.g, res.ghat, res.u))
    est = budget.estimate(pb, runs, record_every)
    # the record alone (no tables, no paths) is what the result holds
    assert est.memory >= arrays
    assert est.memory <= 4 * arrays + 4 * (2 * (pb.nsteps + 1) + 1) * 2 * 8 + 10_000 * runs


def test_estimate_scales_with_horizon_rate_substeps_runs():
    pb = _problem()
    base = budget.estimate(pb, 10).run_steps
    assert base == pytest.approx(10 * pb.nsteps * 1)
    assert budget.estimate(_problem(horizon=0.4), 10).run_steps == pytest.approx(2 * base)
    assert budget.estimate(_problem(substeps=3), 10).run_steps == pytest.approx(3 * base)
    assert budget.estimate(pb, 30).run_steps == pytest.approx(3 * base)


def test_refused_above_available_memory_with_the_numbers(monkeypatch):
    pb = _problem(horizon=0.5)
    est = budget.estimate(pb, 100)
    monkeypatch.setattr(budget, "available_memory", lambda: int(est.memory))  # < est / 0.8
    with pytest.raises(ScenarioError, match=r"memory.*available.*shorten the horizon"):
        budget.check_budget(est, pb, 100)
    monkeypatch.setattr(budget, "available_memory", lambda: int(2 * est.memory))
    budget.check_budget(est, pb, 100)  # within 80 %


def test_refused_on_a_small_disk_and_a_long_job():
    pb = _problem(horizon=0.5)
    est = budget.estimate(pb, 1000, store=True)
    with pytest.raises(ScenarioError, match="of disk"):
        budget.check_budget(est, pb, 1000, disk_free=est.disk / 2)
    with pytest.raises(ScenarioError, match="would take about"):
        budget.check_budget(est, pb, 1000, time_limit=est.seconds / 2)
    budget.check_budget(est, pb, 1000, disk_free=2 * est.disk, time_limit=2 * est.seconds)


def test_available_memory_is_positive_and_below_physical():
    import os

    phys = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    assert 0 < budget.available_memory() <= phys
    assert np.isfinite(budget.available_memory())
