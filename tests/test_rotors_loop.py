"""The numpy closed loop of qdrone-rotors: what the computer is told about the mode (delayed
switches exactly `delay` late, unknown never switches, gains follow the believed mode), the
loop at 250/500/1000 Hz stays bounded, mode paths give different outcomes, the record's
saturation flag agrees with an allocation recomputed here, and bad input is one line, exit 2."""

import json
import math

import numpy as np
import pytest
import tomli_w
from typer.testing import CliRunner

from mjftc.api import prepare
from mjftc.cli import app
from mjftc.model.markov import ModePath
from mjftc.model.mode_information import ModeInformation, believed_path
from mjftc.scenario.schema import resolve_scenario, scenario_dict, scenario_from_dict
from mjftc.sim.reference import reference_run


def _scenario(**sections):
    d = scenario_dict(resolve_scenario("qdrone-rotors"))
    for k, v in sections.items():
        d[k] = {**d[k], **v}
    return scenario_from_dict(d, "test")


SWITCHES = ModePath(np.array([0.0, 0.1234, 0.3107]), np.array([0, 1, 3]), 0.6)


def test_believed_path_delayed_and_unknown():
    """Continuous time: each switch of the chain at s reaches the computer at s + delay (and
    one after the horizon never); unknown is mode 1 throughout."""
    d = ModeInformation(kind="delayed", delay=0.05)
    b = believed_path(SWITCHES, d)
    np.testing.assert_array_equal(b.times, [0.0, 0.1234 + 0.05, 0.3107 + 0.05])
    np.testing.assert_array_equal(b.modes, SWITCHES.modes)
    late = believed_path(SWITCHES, ModeInformation(kind="delayed", delay=0.4))
    np.testing.assert_array_equal(late.times, [0.0, 0.1234 + 0.4])
    u = believed_path(SWITCHES, ModeInformation(kind="unknown"))
    assert u.n_switches == 0 and u.mode_at(0.5) == 0
    assert believed_path(SWITCHES, ModeInformation()) is SWITCHES


def test_record_switches_exactly_delay_late_and_gains_follow_belief():
    """At 1 kHz with delay = 50 ms the computer's mode switches 50 samples after each true
    switch (the first sample at or after s + delay); its u equals the known-mode loop's
    until the first true switch and differs from the next sample on; unknown never
    switches and also departs from the known loop after the switch."""
    runs = {}
    for kind, delay in (("known", 0.0), ("delayed", 0.05), ("unknown", 0.0)):
        sc = _scenario(mode_information={"kind": kind, "delay": delay},
                       simulation={"horizon": 0.6})
        _, pb = prepare(sc)
        runs[kind] = reference_run(pb, 1, 0, path=SWITCHES)
    kn, dl, un = runs["known"], runs["delayed"], runs["unknown"]
    Ts = 1e-3
    np.testing.assert_array_equal(kn.believed, kn.mode)
    true_at = np.flatnonzero(np.diff(kn.mode)) + 1
    seen_at = np.flatnonzero(np.diff(dl.believed)) + 1
    np.testing.assert_array_equal(true_at, [math.ceil(s / Ts) for s in SWITCHES.times[1:]])
    np.testing.assert_array_equal(seen_at, [math.ceil((s + 0.05) / Ts)
                                            for s in SWITCHES.times[1:]])
    np.testing.assert_array_equal(seen_at - true_at, [50, 50])
    np.testing.assert_array_equal(dl.mode, kn.mode)
    assert np.all(un.believed == 0)
    k0 = true_at[0]
    for other in (dl, un):
        np.testing.assert_array_equal(other.u[:k0], kn.u[:k0])
        assert np.max(np.abs(other.u[k0] - kn.u[k0])) > 1e-6


@pytest.mark.parametrize("rate", [250.0, 500.0, 1000.0])
def test_closed_loop_bounded_at_each_rate(rate):
    """From the paper's initial attitude (0.2, -0.2, 0.5) rad, everything on (seed 1, run 4:
    rotor 1 at 50 % from 1.60 s, then rotor 2 at 50 % from 2.48 s): angles stay below
    0.7 rad, rates below 10 rad/s, rotor speeds inside the limits, and from 2 s on the
    angles are within 0.15 rad of level."""
    sc = _scenario(simulation={"horizon": 3.0, "control_rate": rate})
    _, pb = prepare(sc)
    r = reference_run(pb, 1, 4)
    assert set(np.unique(r.mode)) == {0, 1, 2}  # both faults happened
    assert np.all(np.isfinite(r.x))
    assert np.abs(r.x[:, :3]).max() < 0.7 and np.abs(r.x[:, 3:6]).max() < 10.0
    lim = sc.plant
    assert r.x[:, 6:].min() >= lim.rotor_speed_min and r.x[:, 6:].max() <= lim.rotor_speed_max
    assert np.abs(r.x[r.t >= 2.0, :3]).max() < 0.15
    assert r.x.shape == (len(r.t), 10) and r.command.shape == (len(r.t), 4)
    assert r.state_names[6:] == ("w1", "w2", "w3", "w4")


def _late_rms(r, t0=1.5):
    late = r.t >= t0
    return np.sqrt(np.mean(np.sum(r.x[late, :3] ** 2, axis=1)))


def test_mode_paths_give_different_outcomes_and_flags_agree():
    """Five runs of 3 s (seed 1): the RMS attitude error after 1.5 s differs between runs by
    more than 10 % of its mean (the paper's idealised loop: 6e-17 s in settling time, issue
    11), and the mode path is the cause: with ideal sensors the two runs whose path does not
    switch give the same number to 1e-12, the three that do all differ from it by > 1 %.
    In every run the saturation flag is what allocating u for m g here, by solving the
    rotor-by-rotor wrench equations, says."""
    from mjftc.model.plants.rotors import RotorVehicle

    out = {}
    for model in ("imu", "ideal"):
        sc = _scenario(simulation={"horizon": 3.0}, sensors={"model": model})
        _, pb = prepare(sc)
        veh = RotorVehicle(sc.plant, sc.plant.effectiveness)
        W = np.vstack([np.ones(4), veh.positions[:, 1], -veh.positions[:, 0],
                       veh.spins * veh.kM / veh.kF])
        out[model] = []
        for q in range(5):
            r = reference_run(pb, 1, q)
            out[model].append((_late_rms(r), int(np.count_nonzero(np.diff(r.mode)))))
            if model == "ideal":
                continue
            t = np.linalg.solve(W, np.vstack([np.full(len(r.t), veh.hover_thrust), r.u.T]))
            flag = np.any((t < veh.kF * veh.w_min ** 2) | (t > veh.kF * veh.w_max ** 2), axis=0)
            np.testing.assert_array_equal(r.saturated, flag)
            assert np.all((r.command >= veh.w_min) & (r.command <= veh.w_max))
    rms = np.array([v for v, _ in out["imu"]])
    assert rms.std() > 0.1 * rms.mean(), rms
    still = [v for v, n in out["ideal"] if n == 0]
    moved = [v for v, n in out["ideal"] if n > 0]
    assert len(still) == 2 and len(moved) == 3, out["ideal"]
    assert abs(still[0] - still[1]) < 1e-12
    assert all(abs(v - still[0]) > 0.01 * still[0] for v in moved), out["ideal"]


def _write(tmp_path, **sections):
    d = scenario_dict(resolve_scenario("qdrone-rotors"))
    for k, v in sections.items():
        d[k] = {**d[k], **v}
    p = tmp_path / "bad.toml"
    p.write_text(tomli_w.dumps(d))
    return p


BAD = {
    "cannot hover": ({"plant": {"rotor_speed_max": 700.0}},
                     r"plant\.rotor_speed_max = 700.* thrust-to-weight .*<= 1"),
    "effectiveness 0": ({"plant": {"effectiveness": [[1, 1, 1, 1], [0, 1, 1, 1],
                                                     [1, 0.5, 1, 1], [0.7, 1, 0.7, 1]]}},
                        r"plant\.effectiveness\[1\]\[0\] = 0\.0: must be in \(0, 1\]"),
    "effectiveness 1.2": ({"plant": {"effectiveness": [[1, 1, 1, 1.2], [0.5, 1, 1, 1],
                                                       [1, 0.5, 1, 1], [0.7, 1, 0.7, 1]]}},
                          r"plant\.effectiveness\[0\]\[3\] = 1\.2"),
    "singular allocator": ({"plant": {"spin_directions": [1, -1, 1, -1]}},
                           r"plant\.spin_directions = \[1, -1, 1, -1\]: the allocator is "
                           r"singular in mode 1"),
    "negative delay": ({"mode_information": {"delay": -0.01}},
                       r"mode_information: delay = -0\.01 s: must be >= 0"),
    "delay beyond horizon": ({"mode_information": {"delay": 12.0}},
                             r"mode_information\.delay = 12\.0 s is longer than the horizon"),
    "eso bandwidth 0": ({"observer": {"law": "eso", "bandwidth": 0.0, "zeta": 0.0}},
                        r"observer\.bandwidth: .*greater than 0 \(got 0\.0\)"),
    "rigid body": ({"plant": {"rigid_body": "flat"}},
                   r"plant\.rigid_body: .*'nonlinear' or 'linear' \(got 'flat'\)"),
    "negative density": ({"sensors": {"gyro_noise_density": -0.01}},
                         r"sensors\.gyro_noise_density: gyro_noise_density = -0\.01 "
                         r"deg/s/sqrt\(Hz\): must be >= 0"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_one_line_exit_2_nothing_written(tmp_path, case):
    sections, words = BAD[case]
    src = _write(tmp_path, **sections)
    out = tmp_path / "out"
    r = CliRunner().invoke(app, ["simulate", str(src), "--out", str(out)])
    assert r.exit_code == 2, (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    import re

    assert re.search(words, lines[0]), lines[0]
    assert not out.exists()


def test_imu_sensors_need_a_plant_that_measures_angles_and_rates():
    from mjftc.errors import ScenarioError

    sc = resolve_scenario("paper-angles-only").model_copy(deep=True)
    sc.sensors.model = "imu"
    with pytest.raises(ScenarioError, match=r"sensors\.model = 'imu'"):
        prepare(sc)


def test_rotor_vehicle_runs_on_the_kernel_and_the_linear_kinds_delayed_too(tmp_path):
    """simulate runs qdrone-rotors on its compiled kernel: the result is reference_run's
    record to 1e-9 (x the design-state part, the rotor speeds, commands, believed mode and
    saturation beside it), trajectory.csv holds it, and a campaign runs. The paper with a
    delayed mode runs on the linear kernel too, its believed mode recorded the same way
    (tests/test_linear_flight_kernel.py compares it with the numpy loop), and its campaign
    runs, its summary saying what the computer was told."""
    import mjftc
    from mjftc.sim.reference import reference_run

    res = mjftc.simulate("qdrone-rotors", horizon=0.2)
    assert res.engine == "kernel"
    pb = res.problem
    ref = reference_run(pb, pb.scenario.simulation.seed, 0)
    n = pb.system.n
    np.testing.assert_allclose(res.x[0], ref.x[:, :n], rtol=0, atol=1e-9)
    # the rotor speeds and commands to 1e-10 relative (2e-12 measured on an AVX2 host,
    # tighter on AVX-512 ones: numpy's and the kernel's transcendental functions differ
    # in their last bits by host)
    np.testing.assert_allclose(res.plant["x"][0], ref.x[:, n:], rtol=1e-10)
    np.testing.assert_allclose(res.plant["command"][0], ref.command, rtol=1e-10)
    np.testing.assert_array_equal(res.plant["believed"][0], ref.believed)
    np.testing.assert_array_equal(res.plant["saturated"][0], ref.saturated)
    np.testing.assert_allclose(res.u[0], ref.u, rtol=0, atol=1e-9)
    assert res.plant["x_names"] == ref.state_names[n:]
    sc = resolve_scenario("paper").model_copy(deep=True)
    sc.mode_information = ModeInformation(kind="delayed", delay=0.02)
    d = mjftc.simulate(sc)  # the paper's path switches 5 times in 10 s
    assert d.engine == "kernel" and d.plant["x"].shape[2] == 0
    assert (d.plant["believed"][0] != d.mode[0]).any()  # told 20 ms late
    out = tmp_path / "o"
    r = CliRunner().invoke(app, ["simulate", "qdrone-rotors", "--out", str(out),
                                 "--horizon", "0.2"])
    assert r.exit_code == 0, r.output
    import csv

    with open(out / "trajectory.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == ref.t.size
    for j, name in enumerate(ref.command_names):
        np.testing.assert_allclose([float(row[f"cmd:{name}"]) for row in rows],
                                   ref.command[:, j], rtol=1e-10)
    np.testing.assert_allclose([float(row["x:" + ref.state_names[n]]) for row in rows],
                               ref.x[:, n], rtol=1e-10)
    assert [int(row["believed_mode"]) for row in rows] == list(ref.believed + 1)
    short = tmp_path / "short.toml"
    short.write_text(tomli_w.dumps(scenario_dict(_scenario(simulation={"horizon": 0.2}))))
    r = CliRunner().invoke(app, ["montecarlo", str(short), "--runs", "8", "--out",
                                 str(tmp_path / "mc")])
    assert r.exit_code == 0, r.stderr
    assert (tmp_path / "mc" / "summary.json").exists()
    pdir = tmp_path / "pd.toml"
    d2 = scenario_dict(sc)
    pdir.write_text(tomli_w.dumps(d2))
    r = CliRunner().invoke(app, ["montecarlo", str(pdir), "--runs", "8", "--out",
                                 str(tmp_path / "mc2")])
    assert r.exit_code == 0, r.stderr  # the linear kernel runs the delayed mode too
    told = json.loads((tmp_path / "mc2" / "summary.json").read_text())["flight_computer"]
    assert told["mode_information"] == "delayed" and told["delay"] == 0.02


@pytest.mark.parametrize("horizon, rate, ok", [(10.0, 250.0, True), (10.0, 333.0, True),
                                                (1.0005, 1000.0, False),
                                                (0.0001, 1000.0, False), (2.0, 7.5, True),
                                                (1.0, 1e3 / 3, False)])
def test_horizon_must_be_whole_control_periods(tmp_path, horizon, rate, ok):
    """Issue 11's bad input: a control rate that does not divide the horizon is refused in
    one line naming both fields (exit 2, nothing written); rates that divide it run."""
    from mjftc.errors import ScenarioError
    from mjftc.scenario.assemble import _check_whole_periods
    from mjftc.scenario.schema import Simulation

    sim = Simulation(horizon=horizon, control_rate=rate)
    if ok:
        _check_whole_periods(sim)
        return
    with pytest.raises(ScenarioError, match=r"simulation.horizon = .*simulation.control_rate = "):
        _check_whole_periods(sim)
    if rate != 1000.0:  # the paper's rate, for the command line
        return
    r = CliRunner().invoke(app, ["simulate", "paper", "--horizon", str(horizon), "--out",
                                 str(tmp_path / "o")])
    assert r.exit_code == 2 and len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()
