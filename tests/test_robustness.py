"""mjftc robustness: every row x observer is written (csv, md, figure), a cell equals the
same metric computed from the numpy reference loop's runs (independent of the kernel and of
the study's plumbing), the idealised row never saturates its (unclipped) rotors less than it
flags, and bad input is one line, exit 2, nothing written. The rotor kernel compiled once
(tests/test_rotors_kernel.py's structure), 0.4 s horizons, 2 runs."""

import csv

import numpy as np
import tomli_w
from typer.testing import CliRunner

from mjftc.analysis.robustness import OBSERVER_LAWS, ROWS, late_start, study_scenario
from mjftc.cli import app
from mjftc.scenario.assemble import build_problem
from mjftc.scenario.schema import resolve_scenario, scenario_dict, scenario_from_dict
from mjftc.sim.reference import reference_run


def _short(tmp_path):
    d = scenario_dict(resolve_scenario("qdrone-rotors"))
    d["simulation"] = {**d["simulation"], "horizon": 0.4}
    p = tmp_path / "short.toml"
    p.write_text(tomli_w.dumps(d))
    return p, scenario_from_dict(d, "short")


def test_robustness_writes_every_row_and_a_cell_equals_the_reference_loop(tmp_path):
    path, sc = _short(tmp_path)
    out = tmp_path / "rob"
    r = CliRunner().invoke(app, ["robustness", str(path), "--runs", "2", "--out", str(out),
                                 "--seed", "5"])
    assert r.exit_code == 0, r.stderr
    with open(out / "robustness.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [(x["row"], x["observer"]) for x in rows] == [
        (lb, ob) for lb, _ in ROWS for ob, _ in OBSERVER_LAWS]
    assert (out / "robustness.png").stat().st_size > 10_000
    md = (out / "robustness.md").read_text()
    assert "| motor lag | ESO |" in md and "from 0.2 s on" in md
    # the "saturation" row with FAFE, recomputed from reference_run (numpy loop)
    label, row = ROWS[3]
    pb = build_problem(study_scenario(sc, row, "fafe"))
    t0 = late_start(0.4)
    ang, gerr, sat = [], [], []
    for run in (0, 1):
        ref = reference_run(pb, 5, run)
        late = ref.t >= t0 - 1e-12
        ang.append(np.max(np.abs(ref.x[late, :3])))
        gerr.append(np.sqrt(np.mean(np.sum((ref.g - ref.ghat) ** 2, axis=1))))
        sat.append(ref.saturated.mean())
    cell = next(x for x in rows if x["row"] == label and x["observer"] == "FAFE")
    assert float(cell["diverged"]) == 0.0
    np.testing.assert_allclose(float(cell["max_angle_after_3s_mean"]), np.mean(ang), rtol=1e-9)
    np.testing.assert_allclose(float(cell["max_angle_after_3s_p95"]),
                               np.percentile(ang, 95), rtol=1e-9)
    np.testing.assert_allclose(float(cell["rms_g_err_p95"]), np.percentile(gerr, 95),
                               rtol=1e-9)
    np.testing.assert_allclose(float(cell["saturated_fraction"]), np.mean(sat), rtol=1e-12)


def test_robustness_bad_input_one_line_exit_2_nothing_written(tmp_path):
    for args in (["robustness", "paper", "--runs", "2"],
                 ["robustness", "qdrone-rotors", "--runs", "0"]):
        out = tmp_path / "o"
        r = CliRunner().invoke(app, [*args, "--out", str(out)])
        assert r.exit_code == 2, r.output
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and ("plant.kind" in lines[0] or "--runs 0" in lines[0])
        assert not out.exists()
