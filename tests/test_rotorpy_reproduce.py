"""reproduce's RotorPy section (mjftc.integrations.rotorpy_compare): its numbers recomputed
from the two plants directly, its page section read back, and --rotorpy without the extra."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

pytest.importorskip("rotorpy")

from mjftc.api import prepare  # noqa: E402
from mjftc.integrations import rotorpy_compare  # noqa: E402
from mjftc.integrations.rotorpy import rotorpy_problem, rotorpy_run  # noqa: E402
from mjftc.model.mode_information import ModeInformation  # noqa: E402
from mjftc.scenario.schema import resolve_scenario  # noqa: E402
from mjftc.sim.reference import reference_run  # noqa: E402

H = 1.0  # s: short, so "after" is from 0.5 s on


@pytest.fixture(scope="module")
def comparison(tmp_path_factory):
    out = tmp_path_factory.mktemp("rpc") / "rotorpy"
    lines = list(rotorpy_compare.plant_comparison(out, horizon=H, run=8,
                                                  variants=(("fafe", "pd"),)))
    assert lines[-1].startswith("rotorpy: our plant vs RotorPy")
    return out


def test_rows_equal_the_two_plants_run_directly(comparison):
    c = json.loads((comparison / "comparison.json").read_text())
    (row,) = c["rows"]
    assert (row["observer"], row["controller"], c["after"]) == ("fafe", "pd", 0.5)
    sc = resolve_scenario("qdrone-rotors").model_copy(deep=True)
    sc.simulation.horizon = H
    sc.mode_information = ModeInformation(kind="known", delay=0.0)  # the comparison's default
    r = reference_run(prepare(sc, observer="fafe", controller="pd")[1], seed=1, run=8)
    _, pb, veh = rotorpy_problem(sc, observer="fafe", controller="pd")
    res = rotorpy_run(pb, veh, seed=1, run=8)
    late = r.t >= 0.5
    assert row["ours_max_angle_after_3s"] == float(np.abs(r.x[late, :3]).max())
    assert row["rotorpy_max_angle_after_3s"] == float(np.abs(res.x[0][late, :3]).max())
    assert row["max_angle_difference"] == float(np.abs(res.x[0][:, :3] - r.x[:, :3]).max())
    # the two simulators agree closely on a closed loop that holds (docs/ROTORS_ROTORPY.md)
    assert row["max_angle_difference"] < 0.01
    assert (comparison / "attitude.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "| fafe | pd |" in (comparison / "comparison.md").read_text()


def test_the_reproduce_page_shows_it(comparison, reproduce_dir, tmp_path):
    import html5lib

    from mjftc.report.html import write_report

    d = tmp_path / "r"
    shutil.copytree(reproduce_dir, d)
    assert not (d / "rotorpy").exists()  # the session's reproduce ran with --no-rotorpy
    shutil.copytree(comparison, d / "rotorpy")
    page = write_report(d)
    text = page.path.read_text()
    html5lib.HTMLParser(strict=True).parse(text)
    assert 'id="rotorpy-table"' in text and "rotorpy/attitude.svg" in text
    c = json.loads((comparison / "comparison.json").read_text())
    assert f"{c['rows'][0]['rotorpy_max_angle_after_3s']:.4g}" in text


def test_rotorpy_flag_without_the_extra_is_one_line(monkeypatch, tmp_path):
    from typer.testing import CliRunner

    from mjftc.cli import app

    monkeypatch.setattr(rotorpy_compare, "available", lambda: False)
    r = CliRunner().invoke(app, ["reproduce", "--out", str(tmp_path / "o"), "--rotorpy"])
    assert r.exit_code == 2
    assert r.stderr.strip().count("\n") == 0 and "pip install -e '.[rotorpy]'" in r.stderr
    assert not (tmp_path / "o").exists()
