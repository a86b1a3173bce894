"""``mjftc sweep``: the grid, each point against a campaign of the scenario edited by hand,
common random numbers, failing points, resume after ten SIGKILLs, bad input, the report.

References, independent of the sweep code: grids written out by hand and by nested loops;
``run_campaign`` on a scenario edited here field by field (the generator scaled here); the
mode paths of another point, and for ``markov.rate_scale = 2`` the unscaled path at twice
the time (holding times are exponential(1/q): halved exactly by doubling every rate); the
uninterrupted sweep's store; numpy on the stored runs for the page's numbers.

Everything runs on the 2-mode matrices scenario of test_campaign (its kernel is shared with
that file's tests): no kernel of its own.
"""

from __future__ import annotations

import html as html_lib
import json
import os
import re
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from conftest import matrices_scenario
from report_expect import page_tables
from test_campaign import dask_cluster  # noqa: F401 - the fixture (a scheduler and a worker)
from typer.testing import CliRunner

from mjftc.campaign.runner import run_campaign
from mjftc.campaign.sweep import run_sweep
from mjftc.campaign.sweep_grid import grid, parse_set, parse_values, point_scenario
from mjftc.cli import app
from mjftc.errors import UsageError
from mjftc.scenario.schema import dump_scenario, resolve_scenario, scenario_dict

MJFTC = [str(Path(sys.executable).parent / "mjftc")]


def _lin(**sim):
    """test_campaign's linear example with a fixed initial mode (the same kernel)."""
    return matrices_scenario(
        channels={"g": ["0.5", "-0.3"], "f": ["0", "0"]},
        observer={"law": "fafe", "zeta": 0.0, "poles": [-6.0, -7.0, -8.0, -9.0, -10.0, -11.0]},
        randomize={"x0_spread": [0.2, 0.2, 0.1, 0.1]},
        simulation={"horizon": 0.4, "control_rate": 1000.0, "substeps": 1, "seed": 5, **sim},
    )


def _write(sc, path: Path) -> Path:
    path.write_text(dump_scenario(sc))
    return path


# ------------------------------------------------------------------------------ the grid
def test_values_lists_and_ranges():
    assert parse_values("0,0.5,1") == (0.0, 0.5, 1.0)
    assert parse_values("0:1:5") == pytest.approx((0.0, 0.25, 0.5, 0.75, 1.0), abs=1e-15)
    assert parse_values("2:2:1") == (2.0,)
    assert parse_values("log:1:1000:4") == pytest.approx((1.0, 10.0, 100.0, 1000.0),
                                                         rel=1e-14)


def test_product_and_zip_grids_against_nested_loops(paper):
    doc = scenario_dict(paper)
    a = parse_set("observer.zeta=0.5,1,2", doc)
    b = parse_set("controller.epsilon=10:30:3", doc)
    shape, pts = grid([a, b], zip_=False)
    want = []
    for z in (0.5, 1.0, 2.0):  # the first key slowest
        for e in (10.0, 20.0, 30.0):
            want.append((z, e))
    assert shape == (3, 3) and pts == want
    shape, pts = grid([a, parse_set("controller.epsilon=1,2,3", doc)], zip_=True)
    assert shape == (3,) and pts == [(0.5, 1.0), (1.0, 2.0), (2.0, 3.0)]


def test_point_scenario_sets_exactly_the_key(paper):
    doc = scenario_dict(paper)
    axes = [parse_set("plant.effectiveness[2][0]=0.25", doc),
            parse_set("simulation.substeps=2", doc), parse_set("markov.rate_scale=3", doc)]
    sc = point_scenario(doc, axes, (0.25, 2.0, 3.0), None, "test")
    want = [list(r) for r in paper.plant.effectiveness]
    want[2][0] = 0.25
    assert [list(r) for r in sc.plant.effectiveness] == want
    assert sc.simulation.substeps == 2 and isinstance(sc.simulation.substeps, int)
    assert np.array_equal(np.array(sc.markov.generator), 3.0 * np.array(paper.markov.generator))
    rest = scenario_dict(sc)
    for k in ("plant", "simulation", "markov"):
        rest.pop(k), doc.pop(k)
    assert rest == doc  # nothing else changed


@pytest.mark.parametrize("spec, needle", [
    ("observer.zet=1,2", "did you mean observer.zeta"),
    ("plant.effectiveness[4][0]=1", "index out of range"),
    ("plant.effectiveness=1,2", "is a list"),
    ("observer.zeta=a,b", "not a number"),
    ("observer.zeta=0:1", "a:b:n"),
    ("observer.zeta=log:0:1:3", "a > 0"),
    ("simulation.substeps=1.5", "integer"),
    ("simulation.seed=1,2", "cannot be swept"),
    ("simulation.horizon=1,2", "cannot be swept"),
    ("markov.rate_scale=0,1", "must be > 0"),
    ("observer.zeta", "KEY=VALUES"),
])
def test_bad_key_or_value(paper, spec, needle):
    with pytest.raises(UsageError, match="set=") as e:
        parse_set(spec, scenario_dict(paper))
    assert needle in str(e.value)


@pytest.mark.parametrize("args, needle", [
    (["--set", "observer.zet=0,1"], "--set 'observer.zet=0,1': unknown key observer.zet"),
    (["--set", "observer.zeta=-1,1"], "observer.zeta"),  # the schema's ge=0
    (["--set", "observer.zeta=0,1", "--set", "controller.kp=1,2,3", "--zip"], "--zip"),
    (["--set", "observer.zeta=0,1", "--set", "observer.zeta=2"], "twice"),
    (["--set", "observer.zeta=1,1"], "given twice"),
    (["--set", "observer.zeta=0,1", "--metric", "tracking_error.rmss"],
     "did you mean 'tracking_error.rms'"),
    (["--set", "observer.zeta=0,1", "--chunk", 0], "--chunk"),
    (["--set", "observer.zeta=0,1", "--seed", -1], "--seed -1"),
    (["--set", "markov.generator[0][1]=3,4"], "no point of the sweep"),
])
def test_bad_input_is_one_line_exit_2_nothing_written(tmp_path, args, needle):
    toml = _write(_lin(), tmp_path / "lin.toml")
    out = tmp_path / "sw"
    r = subprocess.run([*MJFTC, "sweep", str(toml), "--runs", "8", "--out", str(out),
                        *map(str, args)], capture_output=True, text=True)
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert r.stderr.count("\n") == 1 and needle in r.stderr, r.stderr
    assert "Traceback" not in r.stderr
    assert not out.exists() and list(tmp_path.iterdir()) == [toml]


def test_a_sweep_over_the_limit_is_refused_without_yes(tmp_path):
    toml = _write(_lin(), tmp_path / "lin.toml")
    out = tmp_path / "sw"
    r = subprocess.run([*MJFTC, "sweep", str(toml), "--runs", "100000000", "--out", str(out),
                        "--set", "observer.zeta=0:1:20"], capture_output=True, text=True)
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("\n") == 1, r.stderr
    assert r.stderr.startswith("error: sweep: 20 points (20) x 100000000 runs x 400 steps")
    assert "--yes" in r.stderr and "estimate" in r.stderr, r.stderr
    assert not out.exists()


# ------------------------------------------------------------------------------ the points
SETS = ["controller.kp=9,16", "markov.rate_scale=1,2"]


@pytest.fixture(scope="module")
def product_sweep(tmp_path_factory):
    """A 2 x 2 product sweep of 40 runs in chunks of 16, through the CLI (as a user runs it;
    the general kernel, as the hand-made campaigns below)."""
    d = tmp_path_factory.mktemp("sweep")
    toml = _write(_lin(), d / "lin.toml")
    r = CliRunner().invoke(app, ["sweep", str(toml), "--set", SETS[0], "--set", SETS[1],
                                 "--runs", "40", "--chunk", "16", "--out", str(d / "sw")],
                           env={"MJFTC_KERNEL_SPECIALIZE": "0"})
    assert r.exit_code == 0, r.stderr
    return d / "sw"


def _by_hand(kp: float, scale: float):
    sc = _lin()
    sc.controller.kp = kp
    sc.markov.generator = [[x * scale for x in row] for row in sc.markov.generator]
    return sc


def _point(ds: xr.Dataset, values: dict) -> xr.Dataset:
    return ds.sel(values) if "point" not in ds.dims else ds.isel(point=int(
        np.flatnonzero(np.all([ds[k].values == v for k, v in values.items()], axis=0))[0]))


def _same_as_campaign(sweep_dir: Path, campaign_dir: Path, values: dict, index: int):
    ds = _point(xr.open_zarr(sweep_dir / "sweep.zarr").load(), values)
    dc = xr.open_zarr(campaign_dir / "campaign.zarr").load()
    assert set(dc.data_vars) <= set(ds.data_vars)
    for v in dc.data_vars:
        x, y = ds[v].values, dc[v].values
        assert x.shape == y.shape and np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), v
    sp = json.loads(next((sweep_dir / "points").glob(f"{index:04d}.json")).read_text())
    sc = json.loads((campaign_dir / "summary.json").read_text())
    sp.pop("command"), sc.pop("command")
    assert sp == sc  # every statistic, bit for bit (JSON floats round-trip exactly)


def test_each_point_equals_a_campaign_of_the_scenario_edited_by_hand(product_sweep, tmp_path,
                                                                     monkeypatch):
    monkeypatch.setenv("MJFTC_KERNEL_SPECIALIZE", "0")
    s = json.loads((product_sweep / "summary.json").read_text())
    assert [p["values"] for p in s["points"]] == [
        {"controller.kp": kp, "markov.rate_scale": f} for kp in (9.0, 16.0) for f in (1.0, 2.0)]
    for p in s["points"]:
        kp, f = p["values"]["controller.kp"], p["values"]["markov.rate_scale"]
        out = tmp_path / f"mc{p['index']}"
        run_campaign(_by_hand(kp, f), out, runs=40, chunk=16)
        _same_as_campaign(product_sweep, out, p["values"], p["index"])
        assert p["status"] == "ok" and p["runs_completed"] == 40


def test_zipped_control_rates_equal_campaigns(tmp_path, monkeypatch):
    """simulation.control_rate changes data only (one kernel); 500 Hz and 1 kHz share the
    0.01 s record."""
    monkeypatch.setenv("MJFTC_KERNEL_SPECIALIZE", "0")
    sets = ["simulation.control_rate=500,1000", "observer.zeta=0.2,0.4"]
    s = run_sweep(_lin(), tmp_path / "sw", sets=sets, runs=24, chunk=10, zip_=True)
    assert s["dims"] == ["point"] and s["record_step"] == pytest.approx(0.01, abs=1e-15)
    for p in s["points"]:
        sc = _lin()
        sc.simulation.control_rate = p["values"]["simulation.control_rate"]
        sc.observer.zeta = p["values"]["observer.zeta"]
        run_campaign(sc, tmp_path / f"mc{p['index']}", runs=24, chunk=10)
        _same_as_campaign(tmp_path / "sw", tmp_path / f"mc{p['index']}", p["values"],
                          p["index"])


def test_every_point_shares_one_kernel_structure():
    """Swept values are data: control rate, zeta (the observer's gains), kp and the rates
    give one general kernel structure, compiled once for all points."""
    from mjftc.campaign.sweep import plan_sweep
    from mjftc.sim.engine import structure

    plan = plan_sweep(_lin(), ["simulation.control_rate=250,500,1000", "observer.zeta=0,0.5",
                               "controller.kp=9,30", "markov.rate_scale=1,3"], runs=4)
    assert len(plan.ok) == 24
    assert len({structure(p.problem, specialize=False)[0] for p in plan.ok}) == 1
    assert plan.layout.record_step == pytest.approx(0.012, abs=1e-15)  # 250 Hz and 1 kHz


def test_common_random_numbers(product_sweep):
    """The same mode paths at every kp; at rate_scale 2 each run's path is its rate-1 path
    at twice the time (the record step is 0.01 s: sample k against sample 2k)."""
    ds = xr.open_zarr(product_sweep / "sweep.zarr").load()
    md, dv = ds["mode_t"], ds["diverged"]
    assert not dv.values.any()
    for f in (1.0, 2.0):
        a = md.sel({"controller.kp": 9.0, "markov.rate_scale": f}).values
        b = md.sel({"controller.kp": 16.0, "markov.rate_scale": f}).values
        assert np.array_equal(a, b)
    one = md.sel({"controller.kp": 9.0, "markov.rate_scale": 1.0}).values
    two = md.sel({"controller.kp": 9.0, "markov.rate_scale": 2.0}).values
    T = one.shape[1]
    k = np.arange((T + 1) // 2)
    assert np.array_equal(two[:, k], one[:, 2 * k])
    sw = ds["switches"]
    assert (sw.sel({"markov.rate_scale": 2.0}).values >=
            sw.sel({"markov.rate_scale": 1.0}).values).all()
    assert sw.sel({"markov.rate_scale": 1.0}).values.sum() > 20  # the paths do switch


def test_failed_points_are_recorded_and_the_sweep_goes_on(tmp_path):
    """zeta = 0 makes Theorem 1's LMI design infeasible; kp = 1e7 makes the sampled loop
    diverge. Both are recorded with their reasons; the point between them is a campaign."""
    sc = _lin()
    d = sc.observer.model_dump()
    d.update(design="lmi", poles=None, lmi_lambda=10.0)
    sc.observer = type(sc.observer).model_validate(d)
    s = run_sweep(sc, tmp_path / "sw", sets=["observer.zeta=0,0.5,0.6",
                                             "controller.kp=9,9,1e7"],
                  zip_=True, runs=20, chunk=10)
    bad, ok, div = s["points"]
    assert bad["status"] == "failed" and "DesignInfeasible" in bad["reason"]
    assert "zeta" in bad["reason"] and bad["runs_completed"] == 0
    assert ok["status"] == "ok" and ok["diverged"]["count"] == 0
    assert div["status"] == "diverged" and div["diverged"]["count"] == 20
    assert s["n_failed"] == 1
    led = json.loads((tmp_path / "sw" / "ledger.json").read_text())
    assert list(led["failed"]) == ["0"]
    ds = xr.open_zarr(tmp_path / "sw" / "sweep.zarr")
    st = ds["point_status"].values
    assert st[0].startswith("failed: DesignInfeasible") and st[1] == "ok"
    assert np.isnan(ds["metrics"].values[0]).all()  # nothing stored for the failed point
    assert (ds["switches"].values[0] == -1).all()


# ------------------------------------------------------------------------------ resume
def _completed(out: Path) -> int:
    try:
        return len(json.loads((out / "ledger.json").read_text())["completed"])
    except (FileNotFoundError, json.JSONDecodeError, KeyError):
        return 0


def _stores_equal(a: Path, b: Path):
    da = xr.open_zarr(a / "sweep.zarr", consolidated=True).load()
    db = xr.open_zarr(b / "sweep.zarr", consolidated=True).load()
    assert set(da.data_vars) == set(db.data_vars)
    for v in da.data_vars:
        x, y = da[v].values, db[v].values
        assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), v
    for name in ["summary.json", *(f"points/{p.name}" for p in (a / "points").iterdir())]:
        sa, sb = (json.loads((d / name).read_text()) for d in (a, b))
        sa.pop("command"), sb.pop("command")
        assert sa == sb, name


def _wait_commits(p, out: Path, n: int, timeout: float = 120.0) -> None:
    t0 = time.monotonic()
    while p.poll() is None and _completed(out) < n and time.monotonic() - t0 < timeout:
        time.sleep(0.002)


def test_sigkill_at_random_times_then_resume_equals_uninterrupted(tmp_path, monkeypatch):
    """Ten SIGKILLs at seeded random moments, each of a fresh sweep: during start-up, while
    the store is created (a random delay after its directory or staging directory appears),
    after a random number of commits plus a random delay (chunk writes, ledger commits),
    and after the last commit (the point summaries, the store's statuses, summary.json,
    the figure); each then completed by a resume (in this process: run_sweep, what the
    command runs, without redrawing the figure) to the uninterrupted store, summary and
    point files, bit for bit."""
    from test_campaign_integrity import _kill_at

    from mjftc.report.sweep_figures import DEFAULT_METRICS

    monkeypatch.setenv("MJFTC_KERNEL_SPECIALIZE", "0")  # one kernel, no background compile
    toml = _write(_lin(horizon=1.0), tmp_path / "lin.toml")
    common = ["sweep", str(toml), "--set", "controller.kp=9,16", "--runs", "200",
              "--chunk", "10", "--seed", "3"]
    r = subprocess.run([*MJFTC, *common, "--out", str(tmp_path / "ref")], capture_output=True,
                       text=True)
    assert r.returncode == 0, r.stderr
    rng = np.random.default_rng(15)
    seen = []
    moments = ("start", "creation", *["chunks"] * 7, "end")
    for k, moment in enumerate(moments):
        out = tmp_path / f"k{k}"
        if moment == "creation":
            _kill_at([*common, "--out", out], float(rng.uniform(0.0, 0.1)), out)
        else:
            p = subprocess.Popen([*MJFTC, *common, "--out", str(out)],
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                 start_new_session=True)
            if moment == "start":
                time.sleep(rng.uniform(0.2, 1.0))
            else:
                _wait_commits(p, out, 40 if moment == "end" else int(rng.integers(1, 40)))
                time.sleep(rng.uniform(0.0, 0.5 if moment == "end" else 0.05))
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)  # the CLI and anything it started
            p.wait()
        seen.append(_completed(out) if out.exists() else -1)
        run_sweep(toml, out, sets=["controller.kp=9,16"], runs=200, chunk=10, seed=3,
                  resume=out.exists(), figure_metrics=DEFAULT_METRICS)
        _stores_equal(tmp_path / "ref", out)
        led = json.loads((out / "ledger.json").read_text())
        assert sorted(map(tuple, led["completed"])) == [(q, c) for q in range(2)
                                                         for c in range(20)]
    assert not [x for x in tmp_path.iterdir() if x.name.endswith(".staging")]
    assert min(seen) <= 0 and any(0 < n < 40 for n in seen), seen  # before and between commits
    print("pairs committed at each kill (-1: before the directory):", seen)


def test_worker_processes_and_dask_match_in_process(tmp_path, dask_cluster, monkeypatch):  # noqa: F811
    """The points' chunks on 2 local processes and on a Dask worker (each building the
    points' problems from their TOML) store and summarise what the in-process threads do."""
    monkeypatch.setenv("MJFTC_KERNEL_SPECIALIZE", "0")  # what a Dask sweep runs
    kw = dict(sets=["controller.kp=9,16", "observer.zeta=0,0.3"], runs=30, chunk=10)
    run_sweep(_lin(), tmp_path / "local", **kw)
    run_sweep(_lin(), tmp_path / "procs", workers=2, **kw)
    run_sweep(_lin(), tmp_path / "dask", scheduler=dask_cluster, **kw)
    _stores_equal(tmp_path / "local", tmp_path / "procs")
    _stores_equal(tmp_path / "local", tmp_path / "dask")


def test_resume_with_other_sets_is_refused(product_sweep, tmp_path):
    toml = product_sweep.parent / "lin.toml"
    r = CliRunner().invoke(app, ["sweep", str(toml), "--set", "controller.kp=9,17", "--set",
                                 SETS[1], "--runs", "40", "--out", str(product_sweep),
                                 "--resume"])
    assert r.exit_code == 2 and "another set" in r.stderr, r.stderr


# ------------------------------------------------------------------------------ report
def test_report_renders_a_sweep(product_sweep):
    r = CliRunner().invoke(app, ["report", str(product_sweep)])
    assert r.exit_code == 0, r.stderr
    assert "(sweep," in r.stdout
    html = (product_sweep / "report.html").read_text()
    tabs = page_tables(html)  # strict html5lib
    rows = tabs["sweep-points"]
    ds = xr.open_zarr(product_sweep / "sweep.zarr").load()
    assert len(rows) == 4
    for row in rows:
        kp, f = float(row[1]), float(row[2])
        assert row[3] == "ok" and row[4] == "40"
        ise = ds["ise_e"].sel({"controller.kp": kp, "markov.rate_scale": f}).values
        m = ise.mean()
        half = 1.96 * ise.std(ddof=1) / np.sqrt(ise.size)
        assert row[5] == f"{m:.4g} [{m - half:.4g}, {m + half:.4g}]"
    for i, m in enumerate(("ise_e", "tracking_error.rms")):
        assert re.search(rf'<figure id="sweep-{i}"><svg[^>]*aria-label="mean {m} over the '
                         r'grid"', html)
    for p in range(4):
        assert f"point-{p}" in tabs
    # the command as typed, each --set once per value (shown in the page's header)
    want = shlex.join(["mjftc", "sweep", str(product_sweep.parent / "lin.toml"), "--set", SETS[0],
                       "--set", SETS[1], "--runs", "40", "--out", str(product_sweep),
                       "--chunk", "16"])
    assert ds.attrs["command"] == want
    assert html_lib.escape(want) in html
    assert "PARTIAL" not in html


def test_report_of_an_unfinished_sweep_is_partial(product_sweep, tmp_path):
    import shutil

    d = tmp_path / "part"
    shutil.copytree(product_sweep, d)
    led = json.loads((d / "ledger.json").read_text())
    led["completed"] = [c for c in led["completed"] if c != [3, 2]]
    (d / "ledger.json").write_text(json.dumps(led))
    r = CliRunner().invoke(app, ["report", str(d)])
    assert r.exit_code == 0, r.stderr
    html = (d / "report.html").read_text()
    assert "PARTIAL" in html
    rows = page_tables(html)["sweep-points"]
    assert rows[3][3] == "partial" and rows[3][4] == "32"


def test_packaged_scenario_key_names(paper):
    """Keys are the resolved scenario's (as `mjftc show` prints them)."""
    sc = resolve_scenario("paper")
    doc = scenario_dict(sc)
    for key in ("observer.zeta", "controller.epsilon", "simulation.control_rate",
                "plant.effectiveness[2][0]"):
        parse_set(f"{key}=1,2", doc)
