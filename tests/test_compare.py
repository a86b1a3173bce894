"""Comparisons (mjftc.analysis, mjftc.report): one identical mode path, claims from the runs,
CLI bad input."""

import subprocess
import sys

import numpy as np
import pytest

from mjftc.analysis.claims import Claim, evaluate_claims
from mjftc.analysis.comparison import run_comparison
from mjftc.api import prepare, switch_law
from mjftc.report.comparison import summary_md
from mjftc.report.reproduce import reproduce_comparisons
from mjftc.scenario.schema import scenario_from_dict


@pytest.fixture(scope="module")
def variants():
    # the full paper horizon (5 mode switches for seed 1); 4 runs of ~35 ms
    return run_comparison("paper", ["fafe", "conventional"], ["nftsm", "smc", "pd"], seed=1)


def test_identical_mode_path(variants):
    _, pb = prepare("paper", seed=1)
    path = pb.draw_run(1, 0)[3]
    assert path.n_switches >= 1
    for v in variants:
        p = v.result.paths[0]
        np.testing.assert_array_equal(p.times, path.times)
        np.testing.assert_array_equal(p.modes, path.modes)
        np.testing.assert_array_equal(v.result.mode, variants[0].result.mode)
        np.testing.assert_array_equal(v.result.g, variants[0].result.g)
        np.testing.assert_array_equal(v.result.x[:, 0], variants[0].result.x[:, 0])


def test_variants_differ_and_smc_is_pd_without_switching(variants):
    by = {v.label: v for v in variants}
    assert not np.allclose(by["fafe+nftsm"].result.x, by["fafe+smc"].result.x)
    assert not np.allclose(by["fafe+nftsm"].result.ghat, by["conventional+nftsm"].result.ghat)
    # eta = 0: s = z1' + c z1, a = -c z1' - eps s is the PD with kp = c eps, kd = c + eps,
    # exactly what the tuning rule gives the PD
    np.testing.assert_allclose(by["fafe+smc"].result.x, by["fafe+pd"].result.x, atol=1e-9)


def test_explicit_gain_is_kept(paper):
    sc = paper.model_copy(deep=True)
    # a [controller] section holds its own law's gains only: an explicit SMC slope needs
    # law = "smc" (the NFTSM reference of the rule then takes the shared gains)
    sc.controller = switch_law(sc.controller, "controller", "smc")
    sc.controller.c = 3.0  # assignment marks the field as set, like a file does
    vs = run_comparison(sc, ["fafe"], ["smc"], seed=1, horizon=0.5)
    assert vs[0].scenario.controller.c == 3.0
    assert "explicitly" in vs[0].tuning
    vs = run_comparison("paper", ["fafe"], ["smc"], seed=1, horizon=0.5)
    assert vs[0].tuning.startswith("rule") and vs[0].scenario.controller.c != 5.0


def _m(resp, ss, rel, settle, z1=0.01, iae=1.0):
    return {"onsets": [0.5], "response": {0.5: {"worst": resp, "per_channel": {1: resp}}},
            "ss_est_rms": ss, "ss_est_rel": rel, "settle_max": settle, "z1_late_max": z1,
            "iae": iae, "settle_band": 0.02}


def _verdicts(claims):
    return [c.verdict for c in claims]


def test_claims_false_when_measurements_say_so():
    # FAFE slower and less accurate than conventional, NFTSM slower than NTSM
    m = {"fafe+nftsm": _m(0.9, 0.2, 0.5, 3.0, z1=0.05),
         "conventional+nftsm": _m(0.1, 0.01, 0.05, 1.0),
         "fafe+ntsm": _m(0.1, 0.01, 0.01, 1.0)}
    cl = evaluate_claims(m, seed=7)
    assert _verdicts(cl) == ["not supported"] * 5 + ["not shown by one path"]
    assert "seed 7" in cl[0].evidence and "0.9 s" in cl[0].evidence
    md = summary_md(cl, 7)
    assert md.count("**not supported**") == 5 and "mjftc montecarlo" in md


def test_claims_true_and_never():
    m = {"fafe+nftsm": _m(0.01, 0.001, 0.01, 0.2), "conventional+nftsm": _m(None, 0.1, 0.02, 0.5),
         "fafe+ntsm": _m(0.01, 0.001, 0.01, 0.5)}
    cl = evaluate_claims(m, seed=1)
    assert _verdicts(cl)[:4] == ["supported"] * 4
    assert "conventional never" in cl[0].evidence
    assert _verdicts(cl)[4] == "partly supported"  # inside the band, but not zero


def test_claims_from_runs_carry_their_numbers(variants):
    m = {v.label: v.metrics for v in variants}
    cl = evaluate_claims(m, seed=1)
    ss = m["fafe+nftsm"]["ss_est_rms"]
    assert f"{ss:.4g}" in cl[1].evidence
    assert (cl[1].verdict == "supported") == (ss < m["conventional+nftsm"]["ss_est_rms"])
    assert all(isinstance(c, Claim) for c in cl)


def test_reproduce_comparisons_writes_figures(tmp_path):
    sc, _ = prepare("paper", horizon=3.0)
    res = _paper_res(sc)
    lines = list(reproduce_comparisons(tmp_path, sc, res))
    assert any(line.startswith("claim:") for line in lines)
    names = {p.name for p in (tmp_path / "figures").iterdir()}
    assert {f"fig{k}" for k in range(5, 11)} <= {n.split("_")[0] for n in names}
    text = (tmp_path / "summary.md").read_text()
    assert "seed 1" in text and "stochastic" in text
    # 3 observers x 4 controllers + 2 extra variants, each from its own run
    import pandas as pd

    tab = pd.read_csv(tmp_path / "comparison.csv")
    assert len(tab) == 14 and tab["variant"].is_unique
    assert {(o, c) for o in ("fafe", "conventional", "fafe-zeta0")
            for c in ("nftsm", "ntsm", "smc", "pd")} <= set(zip(tab["observer"],
                                                                tab["controller"],
                                                                strict=True))
    assert tab["iae"].nunique() >= 10  # the variants are different runs
    # the paper's own variant is the paper run: its row recomputed from that run
    row = tab.set_index("variant").loc["fafe+nftsm"]
    t, x, u = res.t, res.x[0], res.u[0]
    zn = np.linalg.norm(x[:, :3], axis=1)
    late = t >= 0.3 * t[-1]
    eg = res.g[0] - res.ghat[0]
    np.testing.assert_allclose(row["iae"], np.trapezoid(zn, t), rtol=1e-8)
    np.testing.assert_allclose(row["energy"], np.trapezoid(np.sum(u**2, axis=1), t), rtol=1e-8)
    np.testing.assert_allclose(row["ss_est_rms"],
                               np.sqrt(np.mean(np.sum(eg[late] ** 2, axis=1))), rtol=1e-8)
    np.testing.assert_allclose(row["u_peak"], np.max(np.abs(u)), rtol=1e-8)


def _paper_res(sc):
    from mjftc.sim.engine import simulate_problem

    _, pb = prepare(sc)
    return simulate_problem(pb, seed=sc.simulation.seed)


# ----------------------------------------------------------------------------- CLI
def _cli(*args):
    return subprocess.run([sys.executable, "-c", "from mjftc.cli import main; main()", *args],
                          capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("opts,needle", [
    (["--observers", "fafe,kalman"], "valid: fafe, conventional"),
    (["--controllers", "nftsm,lqr"], "valid: nftsm, ntsm, smc, pd"),
    (["--controllers", ","], "empty"),
    (["--observers", ""], "empty"),
])
def test_cli_bad_names(tmp_path, opts, needle):
    out = tmp_path / "o"
    r = _cli("compare", "paper", "--out", str(out), *opts)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0]
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_cli_not_second_order(tmp_path):
    import tomli_w

    sc = scenario_from_dict({
        "plant": {"kind": "matrices", "A": [[0, 1, 0], [0, 0, 1], [-1, -2, -3]],
                  "B": [[0], [0], [1]], "C": [[1, 0, 0]], "F": [[0], [0], [1]]},
        "markov": {"generator": [[0.0]]}, "controller": {"law": "pd"},
        "initial": {"x": [0.1, 0, 0]}}, "t")
    from mjftc.scenario.schema import scenario_dict

    path = tmp_path / "odd.toml"
    path.write_text(tomli_w.dumps(scenario_dict(sc)))
    out = tmp_path / "o"
    r = _cli("compare", str(path), "--out", str(out), "--controllers", "pd")
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "second-order" in lines[0]
    assert not out.exists()


def test_cli_writes_everything(tmp_path):
    out = tmp_path / "o"
    r = _cli("compare", "paper", "--out", str(out), "--controllers", "nftsm,ntsm",
             "--horizon", "1", "--seed", "3")
    assert r.returncode == 0, r.stderr
    for v in ("fafe+nftsm", "fafe+ntsm", "conventional+nftsm", "conventional+ntsm"):
        assert (out / v / "trajectory.csv").exists()
    assert (out / "comparison.md").exists()
    assert len(list((out / "figures").glob("*.png"))) == 4
    assert "seed 3" in (out / "comparison.md").read_text()
    _comparison_csv_agrees_with_the_runs(out)


def _comparison_csv_agrees_with_the_runs(out):
    """comparison.csv's numbers recomputed from each variant's trajectory.csv with numpy
    (trapezoid integrals, the last 70 % of the horizon, one sample's time for settling)."""
    import pandas as pd

    tab = pd.read_csv(out / "comparison.csv").set_index("variant")
    for v, row in tab.iterrows():
        df = pd.read_csv(out / v / "trajectory.csv")
        t = df["t"].to_numpy()
        z1 = df[[f"x:{s}" for s in ("phi", "theta", "psi")]].to_numpy()
        u = df[[f"u:{k}" for k in (1, 2, 3)]].to_numpy()
        eg = (df[[f"g:{k}" for k in (1, 2, 3)]].to_numpy()
              - df[[f"ghat:{k}" for k in (1, 2, 3)]].to_numpy())
        late = t >= 0.3 * t[-1]
        zn = np.linalg.norm(z1, axis=1)
        want = {
            "ss_est_rms": np.sqrt(np.mean(np.sum(eg[late] ** 2, axis=1))),
            "z1_late_max": np.max(np.abs(z1[late])),
            "iae": np.trapezoid(zn, t), "ise": np.trapezoid(zn**2, t),
            "energy": np.trapezoid(np.sum(u**2, axis=1), t),
            "u_peak": np.max(np.abs(u)),
            "chattering": np.sum(np.abs(np.diff(u, axis=0))) / t[-1],
        }
        for k, w in want.items():
            np.testing.assert_allclose(row[k], w, rtol=1e-8, err_msg=f"{v} {k}")
        Ts = t[1] - t[0]
        for a, s in enumerate(("phi", "theta", "psi")):
            o = np.flatnonzero(np.abs(z1[:, a]) > 0.02)
            if o.size and o[-1] == t.size - 1:  # outside the band at the end: never
                assert np.isnan(row[f"settle_{s}"]), (v, s)
                continue
            st = t[o[-1] + 1] if o.size else t[0]
            assert abs(row[f"settle_{s}"] - st) <= 1.001 * Ts, (v, s)
        assert row["observer"] == v.split("+")[0] and row["controller"] == v.split("+")[1]


def test_fafe_zeta0_observer_is_designed_for_zeta_zero(paper):
    """'fafe-zeta0' is the observer designed on its own (zeta = 0), unlike
    'conventional' (the FAFE's gains with zeta set to 0)."""
    from mjftc.analysis.comparison import run_comparison

    vs = run_comparison(paper, ["fafe", "conventional", "fafe-zeta0"], ["pd"], 1, horizon=0.5)
    g = {v.observer: v.result.problem.gains for v in vs}
    assert g["fafe-zeta0"].zeta == 0.0 and g["fafe-zeta0"].design["zeta_designed_for"] == 0.0
    assert g["conventional"].zeta == 0.0 and g["conventional"].design["zeta_designed_for"] == 1.0
    assert not np.allclose(g["fafe-zeta0"].L, g["conventional"].L)


_FORKED = """
import os, threading
import numpy as np
from mjftc.analysis import comparison as cmp
from mjftc.api import prepare

assert threading.active_count() == 1
os.environ["MJFTC_ENGINE"] = "reference"
_, pb = prepare("paper", horizon=0.3)
_, pb2 = prepare("paper", horizon=0.3, controller="smc")
_, _, _, path = pb.draw_run(5, 0)
problems = [pb, pb2, pb]
assert cmp._served_workers(problems) == 2
forked = cmp._simulate_all(problems, 5, path)
os.environ["MJFTC_SERVE_PROCESSES"] = "0"
assert cmp._served_workers(problems) == 1
serial = cmp._simulate_all(problems, 5, path)
for a, b, p in zip(forked, serial, problems, strict=True):
    assert a.problem is p and b.problem is p
    for name in ("t", "x", "xhat", "g", "ghat", "u", "mode", "diverged", "div_step"):
        assert getattr(a, name).tobytes() == getattr(b, name).tobytes(), name
assert not np.array_equal(forked[0].u, forked[1].u)  # two laws: two different runs
os.environ["MJFTC_ENGINE"] = "kernel"
del os.environ["MJFTC_SERVE_PROCESSES"]
assert cmp._served_workers(problems) == 1  # the kernel runs them here, in ms
print("ok")
"""


def test_variants_served_by_forked_workers_are_the_serial_bits():
    """A newcomer's first comparison runs on the numpy reference loop (the kernel still
    compiling): the variants then go to one forked process per core. Same bits, every
    recorded array, as one process running them in order. In a fresh process: the fork
    needs a single-threaded one, which the suite's process is not."""
    import os

    if len(os.sched_getaffinity(0)) < 2:
        pytest.skip("needs two cores")
    env = {k: v for k, v in os.environ.items()
           if k not in ("MJFTC_ENGINE", "MJFTC_SERVE_PROCESSES")}
    out = subprocess.run([sys.executable, "-c", _FORKED], capture_output=True, text=True,
                         env=env, timeout=600)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr[-2000:]
