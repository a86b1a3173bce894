"""The command line with "?" rates and the mode-independent design: design and verify hold
for every admissible completion; commands that sample mode paths refuse "?" in one line
naming the entry (exit 2, nothing written)."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from mjftc.cli import app
from mjftc.scenario.schema import dump_scenario, resolve_scenario, scenario_from_dict

runner = CliRunner()


def run(*args):
    return runner.invoke(app, [str(a) for a in args])


def one_line(r, code):
    assert r.exit_code == code, (r.exit_code, r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    return lines[0]


def scenario_file(tmp_path, generator, **observer):
    d = resolve_scenario("paper").model_dump(mode="json", exclude={"base_dir"})
    d["markov"]["generator"] = generator
    d["observer"].update(observer)
    p = tmp_path / "s.toml"
    p.write_text(dump_scenario(scenario_from_dict(d, "t")))
    return p


PARTIAL = [[-0.36, "?", 0.16, 0.04], [0.64, "?", 0.16, 0.04],
           [0.64, 0.16, -0.84, 0.04], [0.64, 0.16, 0.16, -0.96]]


def test_design_and_verify_with_unknown_rates(tmp_path):
    sc = scenario_file(tmp_path, PARTIAL)
    out = tmp_path / "g.json"
    r = run("design", sc, "--out", out)
    assert r.exit_code == 0, r.stderr
    d = json.loads(out.read_text())["design"]
    assert d["certified"] and d["unknown_rates"] == [[1, 2], [2, 2]]
    r = run("verify", sc, "--gains", out)
    assert r.exit_code == 0, r.stdout + r.stderr
    assert "every admissible completion" in r.stdout


@pytest.mark.parametrize("cmd", [["simulate"], ["montecarlo", "--runs", "4"]])
def test_sampling_commands_refuse_unknown_rates(tmp_path, cmd):
    sc = scenario_file(tmp_path, PARTIAL)
    out = tmp_path / "o"
    line = one_line(run(cmd[0], sc, "--out", out, *cmd[1:]), 2)
    assert "markov.generator[1][2] = '?'" in line and "needs every rate" in line
    assert not out.exists()


@pytest.mark.parametrize("entry, words", [("0.5", "a rate is a number"),
                                          ("x", "a rate is a number")])
def test_only_question_mark_is_a_string_rate(tmp_path, entry, words):
    gen = [row[:] for row in PARTIAL]
    gen[0][1] = entry
    p = tmp_path / "s.toml"
    text = scenario_file(tmp_path, PARTIAL).read_text().replace('"?"', f'"{entry}"', 1)
    p.write_text(text)
    line = one_line(run("design", p, "--out", tmp_path / "g.json"), 2)
    assert "markov.generator" in line and words in line
    assert not (tmp_path / "g.json").exists()


def test_rows_that_cannot_be_a_generator_refused(tmp_path):
    gen = [row[:] for row in PARTIAL]
    gen[0] = [-0.1, "?", 0.16, 0.04]  # known rates out of mode 1 sum to 0.2 > 0.1
    sc = scenario_file(tmp_path, gen)
    line = one_line(run("design", sc, "--out", tmp_path / "g.json"), 2)
    assert "row 1" in line and "more than |pi_11| = 0.1" in line
    assert not (tmp_path / "g.json").exists()


def test_design_mode_independent_from_the_scenario(tmp_path):
    sc = scenario_file(tmp_path, PARTIAL, design="lmi-mode-independent")
    out = tmp_path / "g.json"
    r = run("design", sc, "--out", out)
    assert r.exit_code == 0, r.stderr
    data = json.loads(out.read_text())
    assert data["design"]["method"] == "lmi-mode-independent" and data["design"]["certified"]
    assert all(m["L"] == data["modes"][0]["L"] for m in data["modes"])
    # the same file verifies for the paper's exact generator too (any generator)
    r = run("verify", "paper", "--gains", out)
    assert r.exit_code == 0, r.stdout + r.stderr
