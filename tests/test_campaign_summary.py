"""A campaign's summary.json and store recomputed here: statistics from the stored per-run
values with numpy, per-run metrics from the same runs simulated directly, mode occupancy
from a fixed initial mode against the two-state chain's closed form, the figures drawn, an
old-format store refused, and initial-mode probabilities against their law.

Statistical bounds are 4 standard errors, two-sided (false-alarm rate 6.3e-5 per
comparison under the normal approximation; about 30 comparisons here: 2e-3 for the file,
the seed not chosen by trying).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from conftest import matrices_scenario

from mjftc.errors import UsageError
from mjftc.scenario.assemble import build_problem
from mjftc.sim.engine import simulate_problem

RUNS = 2000

#: the conftest chain: 1 -> 2 at rate a, 2 -> 1 at rate b
A_RATE, B_RATE = 2.0, 3.0


def _scenario(**sim):
    """The campaign tests' linear example (tests/test_campaign.py::_linear: same plant and
    kernel structure) started in mode 2 every run."""
    return matrices_scenario(
        channels={"g": ["0.5", "-0.3"], "f": ["0", "0"]},
        observer={"law": "fafe", "zeta": 0.0, "poles": [-6.0, -7.0, -8.0, -9.0, -10.0, -11.0]},
        markov={"initial_mode": 2},
        randomize={"initial_mode": "fixed", "x0_spread": [0.2, 0.2, 0.1, 0.1]},
        simulation={"horizon": 1.0, "control_rate": 1000.0, "substeps": 1, "seed": 8, **sim},
    )


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    from mjftc.report.campaign_figures import run_campaign_with_figures

    out = tmp_path_factory.mktemp("summ") / "mc"
    sc = _scenario()
    s = run_campaign_with_figures(sc, out, runs=RUNS, chunk=500, workers=2)
    return sc, out, s


def _p_mode1(t):
    """P(r(t) = 1) from r(0) = 2: pi_1 (1 - exp(-(a + b) t)), pi_1 = b / (a + b)."""
    lam = A_RATE + B_RATE
    return B_RATE / lam * (1.0 - np.exp(-lam * np.asarray(t)))


def _time_fraction_mode1(T):
    """(1/T) int_0^T P(r(s) = 1) ds in closed form."""
    lam = A_RATE + B_RATE
    return B_RATE / lam * (1.0 - (1.0 - np.exp(-lam * T)) / (lam * T))


def test_occupancy_from_a_fixed_initial_mode_against_the_closed_form(campaign):
    sc, out, s = campaign
    assert sc.markov.generator == [[-A_RATE, A_RATE], [B_RATE, -B_RATE]]
    oc = s["occupancy"]
    ds = xr.open_zarr(out / "campaign.zarr")
    t = ds["time"].values
    T = sc.simulation.horizon
    # the summary's expectations are the closed form
    p1 = _p_mode1(t)
    np.testing.assert_allclose(np.asarray(oc["expected_at_t"]),
                               np.stack([p1, 1 - p1], axis=1), atol=1e-12)
    f1 = _time_fraction_mode1(T)
    np.testing.assert_allclose(oc["expected_time_fraction"], [f1, 1 - f1], rtol=1e-10)
    # and the runs follow it: at t = 0 every run is in mode 2, later binomial 4 sigma
    md = ds["mode_t"].values
    assert np.all(md[:, 0] == 1)
    frac = (md == 0).mean(axis=0)
    np.testing.assert_allclose(np.asarray(oc["fraction_at_t"])[:, 0], frac, rtol=1e-12)
    for j in (5, 10, 20, 40, len(t) - 1):
        sig = np.sqrt(p1[j] * (1 - p1[j]) / RUNS)
        assert abs(frac[j] - p1[j]) < 4 * sig, (t[j], frac[j], p1[j])
    # the time average: the stored time in mode over the runs
    tim = ds["time_in_mode"].values / T
    np.testing.assert_allclose(tim.sum(axis=1), 1.0, rtol=1e-12)
    se = tim[:, 0].std(ddof=1) / np.sqrt(RUNS)
    assert abs(tim[:, 0].mean() - f1) < 4 * se, (tim[:, 0].mean(), f1, se)
    np.testing.assert_allclose(oc["time_fraction_mean"], tim.mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(oc["time_fraction_se"],
                               tim.std(axis=0, ddof=1) / np.sqrt(RUNS), rtol=1e-10)
    np.testing.assert_allclose(oc["z_score"][0], (tim[:, 0].mean() - f1) / se, rtol=1e-8)


def _stats(v):
    f = v[np.isfinite(v)]
    m, sd = f.mean(), f.std(ddof=1)
    h = 1.959963984540054 * sd / np.sqrt(f.size)
    return {"n": f.size, "mean": m, "std": sd, "p5": np.percentile(f, 5),
            "p50": np.median(f), "p95": np.percentile(f, 95), "ci95": [m - h, m + h]}


def _close(got, want, name):
    assert got["n"] == want["n"], name
    for k in ("mean", "std", "p5", "p50", "p95"):
        np.testing.assert_allclose(got[k], want[k], rtol=1e-9, atol=1e-14, err_msg=f"{name} {k}")
    np.testing.assert_allclose(got["ci95"], want["ci95"], rtol=1e-9, atol=1e-14, err_msg=name)


def test_run_statistics_recomputed_from_the_store(campaign):
    """Every metric's n, mean, std, percentiles and 95 % interval, the switches and the
    integral of ||e||^2 (trapezoid rule on the stored error norms), from the store with
    numpy."""
    _, out, s = campaign
    ds = xr.open_zarr(out / "campaign.zarr").load()
    names = [str(m) for m in ds["metric"].values]
    assert set(s["metrics"]) == set(names) and len(names) > 20
    for j, name in enumerate(names):
        v = ds["metrics"].values[:, j]
        if np.isfinite(v).sum() > 1:
            _close(s["metrics"][name], _stats(v), name)
    _close(s["switches"], _stats(ds["switches"].values.astype(float)), "switches")
    e2 = ds["state_error_norm"].values ** 2 + ds["fault_error_norm"].values ** 2
    ise = np.trapezoid(e2, ds["time"].values, axis=1)
    np.testing.assert_allclose(ds["ise_e"].values, ise, rtol=1e-12)
    _close(s["ise_e"], _stats(ise), "ise_e")
    assert s["diverged"] == {"count": 0, "fraction": 0.0}
    assert s["runs_completed"] == RUNS and s["complete"]


def test_per_run_metrics_in_the_store_equal_the_runs_simulated_directly(campaign):
    """The store's metrics of a few runs against the same runs simulated alone on the
    campaign's record grid and measured here with numpy (RMS of ||z1||, ||x - xhat||,
    ||g - ghat|| over the record, peak and RMS of u, the final state; switches and time in
    mode from the path)."""
    sc, out, s = campaign
    ds = xr.open_zarr(out / "campaign.zarr").load()
    pb = build_problem(sc)
    step = int(round(s["record_step"] / pb.Ts))
    runs = [0, 731, RUNS - 1]
    res = simulate_problem(pb, seed=s["seed"], runs=runs, record_every=step)
    k = pb.second_order.k
    met = ds["metrics"]
    for a, q in enumerate(runs):
        z1 = res.x[a, :, :k] - pb.xd
        want = {
            "tracking_error.rms": np.sqrt(np.mean(np.sum(z1**2, axis=1))),
            "tracking_error.peak": np.max(np.linalg.norm(z1, axis=1)),
            "state_estimation_error.rms": np.sqrt(np.mean(np.sum(
                (res.x[a] - res.xhat[a]) ** 2, axis=1))),
            "fault_estimation_error.rms": np.sqrt(np.mean(np.sum(
                (res.g[a] - res.ghat[a]) ** 2, axis=1))),
            "control.peak.1": np.max(np.abs(res.u[a, :, 0])),
            "control.rms.2": np.sqrt(np.mean(res.u[a, :, 1] ** 2)),
            "states.a.final": res.x[a, -1, 0],
        }
        for name, v in want.items():
            np.testing.assert_allclose(float(met.sel(run=q, metric=name)), v, rtol=1e-10,
                                       err_msg=name)
        path = res.paths[a]
        assert int(ds["switches"].values[q]) == path.n_switches
        np.testing.assert_allclose(ds["time_in_mode"].values[q], path.occupation(2), rtol=1e-12)


def test_campaign_figures_are_drawn(campaign):
    _, out, _ = campaign
    pngs = sorted((out / "figures").glob("*.png"))
    assert len(pngs) >= 4
    for p in pngs:
        b = p.read_bytes()
        assert b[:8] == b"\x89PNG\r\n\x1a\n" and len(b) > 10_000, p.name


def test_old_format_store_is_refused_on_resume(tmp_path):
    """A ledger of the first store format (mjftc-campaign/1) is refused with one clear
    line, nothing rewritten; the same through the CLI (exit 2)."""
    from mjftc.campaign.runner import run_campaign
    from mjftc.scenario.schema import dump_scenario

    sc = _scenario(horizon=0.2)
    out = tmp_path / "mc"
    run_campaign(sc, out, runs=20, chunk=10)
    led = out / "ledger.json"
    d = json.loads(led.read_text())
    assert d["format"] == "mjftc-campaign/2"
    d["format"] = "mjftc-campaign/1"
    led.write_text(json.dumps(d))
    before = {p: p.read_bytes() for p in (led, out / "summary.json")}
    with pytest.raises(UsageError, match="another format"):
        run_campaign(sc, out, runs=20, chunk=10, resume=True)
    toml = tmp_path / "s.toml"
    toml.write_text(dump_scenario(sc))
    r = subprocess.run([str(Path(sys.executable).parent / "mjftc"), "montecarlo", str(toml),
                        "--runs", "20", "--chunk", "10", "--out", str(out), "--resume"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "another format" in r.stderr and "Traceback" not in r.stderr
    assert all(p.read_bytes() == b for p, b in before.items())


def test_initial_mode_probabilities_follow_their_law():
    """randomize.initial_mode = [0.1, 0.9]: the drawn initial modes of 4000 runs within 4
    binomial sigma of the probabilities, and the summary's reference distribution starts from
    them."""
    from mjftc.analysis.statistics import transient_occupancy

    w = [0.1, 0.9]
    sc = _scenario()
    sc.randomize.initial_mode = w
    pb = build_problem(sc)
    n = 4000
    first = np.array([pb.draw_run(5, q)[3].modes[0] for q in range(n)])
    frac = np.mean(first == 0)
    assert abs(frac - w[0]) < 4 * np.sqrt(w[0] * w[1] / n), frac
    pt, _ = transient_occupancy(pb, np.array([0.0, 0.5]))
    np.testing.assert_allclose(pt[0], w, rtol=1e-12)


@pytest.mark.parametrize("bound", [None, 0.5])
def test_summary_of_the_chunks_as_they_came_equals_the_store_read_back(tmp_path, monkeypatch,
                                                                      bound):
    """A new campaign's summary is reduced from its chunks as they finish (summary.Record,
    chunks out of run order with two workers), never reading the record back; the same
    store summarised from its files (as after --resume) gives every number bit for bit,
    also with diverged runs (NaN after their divergence: bound 0.5 diverges about 3/4)."""
    from mjftc.campaign import summary as S
    from mjftc.campaign.runner import run_campaign

    calls = []
    real = S._time_pass

    def counted(*a, **k):
        calls.append(1)
        return real(*a, **k)

    monkeypatch.setattr(S, "_time_pass", counted)
    sim = {} if bound is None else {"divergence_bound": bound}
    out = tmp_path / "mc"
    s = run_campaign(_scenario(**sim), out, runs=300, chunk=32, workers=2)
    assert not calls  # the record was not read back
    if bound is not None:
        assert 0 < s["diverged"]["count"] < 300, s["diverged"]
    again = S.compute_summary(out)
    assert calls  # this one was
    drop = {"mjftc_version", "command"}
    got, want = ({k: v for k, v in S._jsonable(d).items() if k not in drop} for d in (s, again))
    assert json.dumps(got) == json.dumps(want)
