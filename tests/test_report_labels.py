"""Figures and tables of a plant given by its matrices carry its own names and units (not the
quadrotor's "N m" and "attitude"); the quadrotor keeps the paper's titles."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import matrices_scenario

from mjftc.report.labels import common_unit, estimate_name, label, per_s, squared, times_s

NAMED = {"states": ["pos_a", "pos_b", "vel_a", "vel_b"], "units": ["m", "m", "m/s", "m/s"],
         "inputs": ["F_a", "F_b"], "input_units": ["N", "N"],
         "faults": ["d_a", "d_b"], "fault_units": ["m/s^2", "m/s^2"]}


def test_unit_algebra():
    assert squared("N m") == "N² m²" and squared("rad") == "rad²"
    assert squared("rad/s") == "rad²/s²" and squared("m/s^2") == "(m/s^2)²"
    assert times_s(squared("N m")) == "N² m² s" and times_s("rad") == "rad s"
    assert per_s("N m") == "N m/s" and per_s("-") == "1/s"
    assert common_unit(["N m"] * 3) == "N m" and common_unit(["", ""]) == "-"
    assert common_unit(["m", "rad"]) == "m | rad"
    assert label("x1", "") == "x1 [-]" and label("d_a", "m/s^2") == "d_a [m/s^2]"
    assert estimate_name("g_roll") == "ĝ_roll" and estimate_name("d_a") == "d_a est."


@pytest.fixture(scope="module")
def named_run():
    import mjftc

    sc = matrices_scenario(plant=NAMED, channels={"g": ["0.5*sin(4*t)", "0.2"],
                                                  "f": ["0", "0"]})
    return mjftc.simulate(sc, seed=1)


def _texts(fig):
    out = []
    for ax in fig.axes:
        out += [ax.get_ylabel(), ax.get_xlabel(), ax.get_title()]
        leg = ax.get_legend()
        if leg is not None:
            out += [t.get_text() for t in leg.get_texts()]
    return out


def test_run_figures_name_the_matrices_plant(named_run):
    from mjftc.report.figures import fig_estimates, fig_states
    from mjftc.report.labels import half_title

    s = [("FAFE + PD", named_run, 0)]
    fe = fig_estimates(s)
    ylabels = [ax.get_ylabel() for ax in fe.axes]
    assert ylabels == ["d_a [m/s^2]", "d_b [m/s^2]"]
    texts = _texts(fe)
    assert "d_a (true)" in texts and "d_b est., FAFE + PD" in texts
    assert not any("N m" in t for t in texts)
    t7 = half_title(named_run, "x1", "Fig. 7: attitude angles", "Fig. 7")
    t8 = half_title(named_run, "x2", "Fig. 8: angular rates", "Fig. 8")
    assert t7 == "Fig. 7 layout: x1 states (pos_a, pos_b)"
    assert t8 == "Fig. 8 layout: x2 states (vel_a, vel_b)"
    f7 = fig_states(s, "x1", t7)
    assert [ax.get_ylabel() for ax in f7.axes] == ["pos_a [m]", "pos_b [m]"]
    assert f7.axes[0].get_title() == t7
    f8 = fig_states(s, "x2", t8)
    assert [ax.get_ylabel() for ax in f8.axes] == ["vel_a [m/s]", "vel_b [m/s]"]


def test_second_moment_label_from_units(named_run, paper):
    from mjftc.report.figures import second_moment_label
    from mjftc.scenario.assemble import build_system

    assert second_moment_label(named_run.problem.system) == \
        "second moment (m^2, (m/s)^2, (m/s^2)^2)"
    assert second_moment_label(build_system(paper)) == \
        "second moment (rad^2, (rad/s)^2, (N m)^2)"


def test_paper_titles_stay_for_the_quadrotor(paper):
    from mjftc.report.labels import half_title, is_paper_plant

    assert is_paper_plant(paper)

    class _Res:  # half_title reads only the problem's scenario, system and k
        class problem:  # noqa: N801
            scenario = paper

    assert half_title(_Res, "x1", "Fig. 7: attitude angles", "Fig. 7") == \
        "Fig. 7: attitude angles"


def test_comparison_table_in_the_systems_units(named_run):
    from mjftc.analysis.comparison import Variant, variant_metrics
    from mjftc.report.comparison import comparison_csv, comparison_md

    sc = named_run.problem.scenario
    v = Variant("fafe+pd", "fafe", "pd", sc, named_run, "scenario", variant_metrics(named_run))
    md = comparison_md([v])
    assert "[m/s^2]" in md and f"±{v.metrics['settle_band']:g} m [s]" in md
    assert "N m" not in md and "rad" not in md
    assert "`iae` [m s]" in md and "`ise` [m² s]" in md and "`u_peak` [N]" in md
    assert "[N² s]" in md and "[N/s]" in md
    header = comparison_csv([v]).splitlines()[0].split(",")
    assert "settle_pos_a" in header and "overshoot_pos_b" in header
    assert not any(h.endswith(("_g1", "_g2")) for h in header)
    per_channel = [h for h in header if h.startswith("resp_") and not h.endswith("s")]
    assert all(h.endswith(("_d_a", "_d_b")) for h in per_channel), per_channel
    from mjftc.report.comparison import _fault_name

    assert [_fault_name(v, c) for c in (1, 2)] == ["d_a", "d_b"]


def test_campaign_bands_name_the_states(named_run, paper):
    from mjftc.report.campaign_figures import _attitude_bands
    from mjftc.scenario.assemble import build_system

    t = np.linspace(0, 1, 5)
    band = np.zeros((5, 3)).tolist()
    B = {"attitude.pos_a": band, "attitude.pos_b": band}
    sc = named_run.problem.scenario
    fig = _attitude_bands(t, B, 10, (sc, named_run.problem.system))
    assert [ax.get_ylabel() for ax in fig.axes] == ["pos_a [m]", "pos_b [m]"]
    assert fig._suptitle.get_text() == "x1 states (pos_a, pos_b) over 10 runs: 5-50-95 % " \
        "percentile bands"
    Bp = {f"attitude.{a}": band for a in ("phi", "theta", "psi")}
    fig = _attitude_bands(t, Bp, 10, (paper, build_system(paper)))
    assert [ax.get_ylabel() for ax in fig.axes] == ["phi [rad]", "theta [rad]", "psi [rad]"]
    assert fig._suptitle.get_text().startswith("Attitude over 10 runs")


def test_simulate_summary_line_in_fault_units(named_run, capsys, tmp_path):
    from mjftc.cli.simulate import _summary

    _summary(named_run.metrics(0), tmp_path, named_run.problem.system)
    line = capsys.readouterr().out
    assert " m/s^2; mode switches" in line and "N m" not in line
