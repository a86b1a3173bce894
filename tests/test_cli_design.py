"""``mjftc design`` / ``mjftc verify``: exit codes, one-line errors, nothing written."""

from __future__ import annotations

import json

import pytest
import typer
from typer.testing import CliRunner

from mjftc.cli.design import register

runner = CliRunner()


def _app():
    try:
        from mjftc.cli import app

        return app
    except ImportError:  # pragma: no cover - before the main app existed
        app = typer.Typer()
        register(app)
        return app


APP = _app()


def run(*args):
    return runner.invoke(APP, list(args))


def one_line_error(r, code):
    assert r.exit_code == code, (r.exit_code, r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), r.stderr
    assert "Traceback" not in r.stderr


@pytest.fixture(scope="module")
def gains_file(tmp_path_factory):
    out = tmp_path_factory.mktemp("g") / "gains.json"
    r = run("design", "paper", "--out", str(out))
    assert r.exit_code == 0, r.stderr
    return out


def test_design_then_verify(gains_file, tmp_path):
    data = json.loads(gains_file.read_text())
    assert data["design"]["method"] == "lmi" and data["design"]["certified"]
    r = run("verify", "paper", "--gains", str(gains_file))
    assert r.exit_code == 0, r.stdout + r.stderr
    assert "CERTIFIED" in r.stdout
    r = run("verify", "paper", "--gains", str(gains_file), "--json", "--plot", str(tmp_path / "p"))
    assert r.exit_code == 0, r.stderr
    cert = json.loads(r.stdout)
    assert cert["certified"] and cert["ms_abscissa"] < 0
    png = tmp_path / "p" / "second_moment.png"
    assert png.exists() and png.read_bytes()[:4] == b"\x89PNG"


def test_verify_not_certified(gains_file, tmp_path):
    data = json.loads(gains_file.read_text())
    for md in data["modes"]:
        md["L"] = [[0.0] * len(row) for row in md["L"]]
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data))
    r = run("verify", "paper", "--gains", str(bad))
    assert r.exit_code == 1
    assert "NOT certified" in r.stdout


def test_angles_only_diagnosis(tmp_path):
    out = tmp_path / "g.json"
    r = run("design", "paper-angles-only", "--out", str(out))
    one_line_error(r, 1)
    assert "C F = 0" in r.stderr and "angles_and_rates" in r.stderr
    assert not out.exists()


@pytest.mark.parametrize("extra", [["--solver", "gurobi"], ["--solver", "mosek"],
                                   ["--margin", "-1"], ["--decay", "-0.5"],
                                   ["--decay", "1", "--max-decay"]])
def test_design_bad_input(tmp_path, extra):
    import cvxpy as cp

    if "mosek" in extra and "MOSEK" in cp.installed_solvers():
        pytest.skip("mosek installed")
    out = tmp_path / "g.json"
    r = run("design", "paper", "--out", str(out), *extra)
    one_line_error(r, 2)
    assert not out.exists() and not list(tmp_path.iterdir())


def test_design_words_library_parameters_as_flags(tmp_path):
    """design_lmi names its parameter (solver=...); the command says its flag."""
    from mjftc.design.solvers import solver_name
    from mjftc.errors import UsageError

    with pytest.raises(UsageError, match=r"^solver='gurobi': unknown"):
        solver_name("gurobi")
    r = run("design", "paper", "--out", str(tmp_path / "g.json"), "--solver", "gurobi")
    one_line_error(r, 2)
    assert r.stderr.startswith("error: --solver 'gurobi': unknown; choose one of clarabel")


def test_design_unknown_scenario(tmp_path):
    r = run("design", "no-such-scenario", "--out", str(tmp_path / "g.json"))
    one_line_error(r, 2)
    assert not list(tmp_path.iterdir())


def _bad_files(gains_file, tmp_path):
    data = json.loads(gains_file.read_text())
    p = {}
    p["malformed"] = tmp_path / "malformed.json"
    p["malformed"].write_text('{"modes": [')
    two = dict(data, modes=data["modes"][:2])
    p["shape"] = tmp_path / "shape.json"
    p["shape"].write_text(json.dumps(two))
    nan = json.loads(gains_file.read_text())
    nan["modes"][0]["L"][0][0] = float("nan")
    p["nonfinite"] = tmp_path / "nan.json"
    p["nonfinite"].write_text(json.dumps(nan))
    p["missing"] = tmp_path / "missing.json"
    return p


@pytest.mark.parametrize("case", ["malformed", "shape", "nonfinite", "missing"])
def test_verify_bad_input(gains_file, tmp_path, case):
    f = _bad_files(gains_file, tmp_path)[case]
    plot = tmp_path / "plots"
    r = run("verify", "paper", "--gains", str(f), "--plot", str(plot))
    one_line_error(r, 2)
    assert not plot.exists()
