"""The bad-input contract, case by case: every hostile input of issue 15's catalogue (and
more of each kind) ends with exit code 2, one line on stderr that names the field or the
value, no traceback, and nothing written.

Each case runs the command line in this process (:func:`mjftc.cli.app.run`, what the
console script runs, usage errors included) in a fresh directory, and compares the
directory's files (names, sizes, modification times) before and after: the reference is
the file system itself, not the code's own report. No case gets as far as a simulation:
each is refused in validation, so no kernel is compiled or run here.
"""

from __future__ import annotations

import copy
import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest
import tomli_w
from conftest import MATRICES

from mjftc.cli.app import run

#: conftest's small matrices scenario (the structure of tests/test_campaign.py's linear
#: example), with signals, pole-placed gains and a short horizon
BASE = {
    **copy.deepcopy(MATRICES),
    "channels": {"g": ["0.5", "-0.3"], "f": ["0", "0"]},
    "observer": {"law": "fafe", "zeta": 0.0, "poles": [-6.0, -7.0, -8.0, -9.0, -10.0, -11.0]},
    "simulation": {"horizon": 0.2, "control_rate": 1000.0, "substeps": 1, "seed": 5},
}


def _set(doc: dict, path: str, value):
    """``doc`` with the dotted ``path`` (``a.b[1][0]``) set to ``value`` (a copy)."""
    doc = copy.deepcopy(doc)
    keys = []
    for part in path.split("."):
        name, _, rest = part.partition("[")
        keys.append(name)
        if rest:
            keys += [int(i) for i in rest.rstrip("]").split("][")]
    d = doc
    for k in keys[:-1]:
        d = d.setdefault(k, {}) if isinstance(k, str) else d[k]
    d[keys[-1]] = value
    return doc


def _toml(doc: dict) -> str:
    return tomli_w.dumps(doc)


def _snapshot(root: Path) -> dict:
    out = {}
    for dirpath, dirs, files in os.walk(root):
        for nm in dirs + files:
            p = Path(dirpath) / nm
            st = p.lstat()
            out[p.relative_to(root).as_posix()] = (st.st_size, st.st_mtime_ns,
                                                   p.is_dir())
    return out


def _contract(tmp: Path, args: list, needles, capsys, watch: Path | None = None):
    """Run ``args`` in ``tmp``: exit 2, one line on stderr with every needle, no
    traceback, nothing written under ``tmp`` (or ``watch``)."""
    watch = watch or tmp
    before = _snapshot(watch)
    capsys.readouterr()
    code = run([str(a) for a in args])
    out, err = capsys.readouterr()
    assert code == 2, (code, out, err)
    assert "Traceback" not in err and "Traceback" not in out
    assert err.endswith("\n") and err.count("\n") == 1, err
    for n in ([needles] if isinstance(needles, str) else needles):
        assert n.lower() in err.lower(), (n, err)
    assert _snapshot(watch) == before, "something was written"


# ------------------------------------------------------------------ scenario files
def _mutated(path, value):
    return lambda tmp: _toml(_set(BASE, path, value))


def _raw(text):
    return lambda tmp: text


def _pieces(pieces):
    return lambda tmp: _toml(_set(_set(BASE, "signals", {"s": pieces}), "channels.g",
                                  ["s", "0"]))


def _signals(sig: dict, g0="s"):
    return lambda tmp: _toml(_set(_set(BASE, "signals", sig), "channels.g", [g0, "0"]))


def _doubling(n):
    sig = {"s0": "t"}
    for k in range(1, n + 1):
        sig[f"s{k}"] = f"s{k - 1} + s{k - 1}"
    return _signals(sig, f"s{n}")


def _section(name, value):
    return lambda tmp: _toml({**copy.deepcopy(BASE), name: value})


def _deep_array(depth):
    return lambda tmp: _toml(BASE) + "\nx = " + "[" * depth + "1" + "]" * depth + "\n"


def _deep_tables(depth):
    return lambda tmp: "a = " + "{b = " * depth + "1" + "}" * depth + "\n"


SCENARIO_CASES = {
    # reading
    "undecodable_bytes": (lambda tmp: b"\xff\xfe\x00garbage\x80", "not UTF-8"),
    "latin1_comment": (lambda tmp: (_toml(BASE) + "# caf\xe9\n").encode("latin-1"), "UTF-8"),
    "nul_byte": (lambda tmp: _toml(BASE) + "\x00\n", "invalid TOML"),
    "too_large": (lambda tmp: _toml(BASE) + ("#" * 99 + "\n") * 50_000, "larger than"),
    "invalid_toml": (_raw("x = [1,"), "invalid TOML"),
    "deep_array_10000": (_deep_array(10_000), "nested deeper"),
    "deep_array_17": (_deep_array(17), "nested deeper than 16"),
    "deep_inline_tables": (_deep_tables(5000), "nested deeper"),
    "deep_dotted_table": (lambda tmp: "[" + ".".join(["a"] * 3000) + "]\nx = 1\n",
                          "nested deeper"),
    # strict types
    "numeric_string_horizon": (_mutated("simulation.horizon", "1.0"), "simulation.horizon"),
    "bool_horizon": (_mutated("simulation.horizon", True), "simulation.horizon"),
    "numeric_string_rate": (_mutated("simulation.control_rate", "1e3"), "control_rate"),
    "float_substeps": (_mutated("simulation.substeps", 4.0), "substeps"),
    "bool_substeps": (_mutated("simulation.substeps", True), "substeps"),
    "string_seed": (_mutated("simulation.seed", "1"), "seed"),
    "seed_beyond_64_bits": (_raw(_toml(BASE).replace("seed = 5", f"seed = {2**70}")),
                            ["seed", "64 bits"]),
    "negative_seed": (_mutated("simulation.seed", -1), "seed"),
    "string_in_generator": (_mutated("markov.generator[0][1]", "2.0"), "markov.generator"),
    "bool_in_generator": (_mutated("markov.generator[0][1]", True), "markov.generator"),
    "ragged_generator": (_mutated("markov.generator", [[-2.0, 2.0], [3.0]]), "generator"),
    "nonsquare_generator": (_mutated("markov.generator", [[-2.0, 2.0, 0.0], [3.0, -3.0, 0.0]]),
                            "generator"),
    "generator_rows_not_zero": (_mutated("markov.generator", [[-2.0, 1.0], [3.0, -3.0]]),
                                "generator"),
    "generator_1e300": (_mutated("markov.generator", [[-1e300, 1e300], [3.0, -3.0]]),
                        ["generator", "1e+300"]),
    "generator_rates_1e9": (lambda tmp: _toml(_set(_set(BASE, "simulation.horizon", 10.0),
                                                   "markov.generator",
                                                   [[-1e9, 1e9], [1e9, -1e9]])),
                            ["mode switches", "memory"]),
    "F_1e308": (_mutated("plant.F[2][0]", 1e308), ["plant", "1e+308"]),
    "A_ragged": (_mutated("plant.A", [[0, 1], [2]]), "plant.A"),
    "A_string_entry": (_mutated("plant.A[0][0][0]", "x"), "plant.A"),
    "A_bool_entry": (_mutated("plant.C[0][0]", True), "plant.C"),
    "A_nan": (_mutated("plant.A[0][2][0]", float("nan")), "plant.A"),
    "initial_x_length": (_mutated("initial.x", [0.1, 0.2]), "initial.x"),
    "initial_x_string": (_mutated("initial.x", ["0.1", 0, 0, 0]), "initial.x"),
    "initial_x_inf": (_mutated("initial.x[0]", float("inf")), "initial.x"),
    "unknown_plant_kind": (_mutated("plant.kind", "zeppelin"), "zeppelin"),
    "field_of_another_kind_mass": (_mutated("plant.mass", 1.0), ["plant.mass", "quadrotor"]),
    "field_of_another_kind_A": (_section("plant", {"kind": "quadrotor", "A": [[1.0]]}),
                                ["plant.A", "matrices"]),
    "unknown_top_key": (_section("simulations", {}), "simulations"),
    "unknown_simulation_key": (_mutated("simulation.horizn", 1.0), "horizn"),
    "horizon_below_one_period": (_mutated("simulation.horizon", 0.0004), "horizon"),
    "horizon_zero": (_mutated("simulation.horizon", 0.0), "horizon"),
    "horizon_negative": (_mutated("simulation.horizon", -1.0), "horizon"),
    "horizon_nan": (_raw(_toml(BASE).replace("horizon = 0.2", "horizon = nan")), "horizon"),
    "horizon_inf": (_raw(_toml(BASE).replace("horizon = 0.2", "horizon = inf")), "horizon"),
    "horizon_1e9": (_mutated("simulation.horizon", 1e9), ["horizon", "memory"]),
    "control_rate_1e9": (_mutated("simulation.control_rate", 1e9), ["control_rate", "memory"]),
    "substeps_1e9": (_mutated("simulation.substeps", 10**9), ["substeps", "memory"]),
    "control_rate_zero": (_mutated("simulation.control_rate", 0.0), "control_rate"),
    "divergence_bound_negative": (_mutated("simulation.divergence_bound", -1.0),
                                  "divergence_bound"),
    "plant_not_a_table": (_section("plant", 3), "plant"),
    "markov_not_a_table": (_section("markov", [1, 2]), "markov"),
    # signals and expressions
    "piece_not_a_table": (_pieces(["t", "0"]), "signals.s[0]"),
    "piece_without_expr": (_pieces([{"until": 0.1}, {"expr": "0"}]), "signals.s[0].expr"),
    "piece_unknown_key": (_pieces([{"until": 0.1, "expr": "t", "unitl": 1}, {"expr": "0"}]),
                          "unitl"),
    "piece_until_nan": (lambda tmp: _pieces([{"until": 0.5, "expr": "t"}, {"expr": "0"}])(tmp)
                        .replace("until = 0.5", "until = nan"), "signals.s[0].until"),
    "piece_until_negative": (_pieces([{"until": -1.0, "expr": "t"}, {"expr": "0"}]),
                             "signals.s[0].until"),
    "piece_until_string": (_pieces([{"until": "0.1", "expr": "t"}, {"expr": "0"}]),
                           "signals.s[0].until"),
    "piece_until_bool": (_pieces([{"until": True, "expr": "t"}, {"expr": "0"}]),
                         "signals.s[0].until"),
    "breaks_not_increasing": (_pieces([{"until": 0.2, "expr": "t"}, {"until": 0.1, "expr": "1"},
                                       {"expr": "0"}]), "breaks must increase"),
    "last_piece_with_until": (_pieces([{"until": 0.2, "expr": "t"}]), "last piece"),
    "too_many_pieces": (_pieces([{"until": 0.001 * (k + 1), "expr": "t"} for k in range(300)]
                                + [{"expr": "0"}]), ["301 pieces", "256"]),
    "expression_too_long": (_signals({"s": " + ".join(["t"] * 2000)}), ["characters", "2000"]),
    "expression_deep_sums": (_signals({"s": "(" * 150 + "t" + " + 1)" * 150}),
                             "deeper than 48"),
    "expression_deep_unary": (_signals({"s": "-" * 1500 + "t"}), ["signals.s", "48"]),
    "expression_deep_calls": (_signals({"s": "sin(" * 60 + "t" + ")" * 60}), "deeper than 48"),
    "self_reference_doubling_40": (_doubling(40), ["operations", "20000"]),
    "eval_style_import": (_signals({"s": "__import__('os').system('true')"}), "only calls"),
    "attribute_access": (_signals({"s": "t.real"}), "not allowed"),
    "unknown_name": (_signals({"s": "tt + 1"}), "unknown name 'tt'"),
    "reserved_signal_name": (_signals({"sin": "t"}, "0"), "signals.sin"),
    "signal_is_a_table": (_signals({"s": {"expr": "t"}}), "signals.s"),
    "signal_is_bool": (_signals({"s": True}), "signals.s"),
    "unknown_channel": (_mutated("channels.h", ["0"]), "'h'"),
    "channel_count": (_mutated("channels.g", ["0"]), "channels.g"),
    # sections of the components
    "unknown_observer_law": (_mutated("observer.law", "kalman"), "kalman"),
    "unknown_controller_law": (_mutated("controller.law", "lqr"), "lqr"),
    "controller_gain_string": (_mutated("controller.kp", "9"), "controller.kp"),
    "observer_zeta_string": (_mutated("observer.zeta", "0"), "observer.zeta"),
    "observer_pole_positive": (_mutated("observer.poles[0]", 6.0), "poles"),
    "randomize_undeclared_parameter": (_mutated("randomize.parameters",
                                                {"m": {"dist": "uniform", "low": 0, "high": 1}}),
                                       "randomize.parameters.m"),
    "randomize_bad_probabilities": (_mutated("randomize.initial_mode", [0.5, 0.9]),
                                    "randomize.initial_mode"),
    "initial_mode_out_of_range": (_mutated("markov.initial_mode", 3), "markov.initial_mode"),
    "delay_beyond_horizon": (_mutated("mode_information", {"kind": "delayed", "delay": 5.0}),
                             "mode_information.delay"),
}


@pytest.mark.parametrize("case", list(SCENARIO_CASES))
def test_scenario_file(case, tmp_path, capsys):
    make, needle = SCENARIO_CASES[case]
    src = tmp_path / "bad.toml"
    data = make(tmp_path)
    (src.write_bytes if isinstance(data, bytes) else src.write_text)(data)
    _contract(tmp_path, ["simulate", src, "--out", tmp_path / "out"], needle, capsys)


def test_the_base_scenario_is_valid():
    """The catalogue's cases differ from a valid scenario in the one field they name."""
    from mjftc.scenario.assemble import build_problem
    from mjftc.scenario.schema import scenario_from_dict

    build_problem(scenario_from_dict(copy.deepcopy(BASE), "base"))


@pytest.mark.parametrize("path, needle", [
    ("/dev/zero", "larger than"),
    ("DIR", "cannot be read"),
])
def test_scenario_special_files(path, needle, tmp_path, capsys):
    if path == "DIR":
        (tmp_path / "d.toml").mkdir()
        path = tmp_path / "d.toml"
    elif not Path(path).exists():
        pytest.skip(f"{path} does not exist here")
    _contract(tmp_path, ["simulate", path, "--out", tmp_path / "out"], needle, capsys)


# ------------------------------------------------------------------ gains files
GOOD_GAINS = {"format": "mjftc-gains/1", "zeta": 0.0, "Lambda": [[1.0, 0.0], [0.0, 1.0]],
              "modes": [{"mode": k + 1, "L": [[0.0] * 4] * 4, "T": [[0.0] * 4] * 2}
                        for k in range(2)]}

GAINS_CASES = {
    "dev_zero": (None, "larger than"),
    "undecodable": (b"\xff\xfe\xfd", "not UTF-8"),
    "invalid_json": ("{\"modes\": [", "invalid JSON"),
    "deep_nesting": ("[" * 100_000 + "]" * 100_000, "nested deeper"),
    "null_document": ("null", "top level"),
    "missing_lambda": (json.dumps({k: v for k, v in GOOD_GAINS.items() if k != "Lambda"}),
                       "Lambda"),
    "ragged_L": (json.dumps(_set(GOOD_GAINS, "modes[0].L", [[0.0] * 4, [0.0]])), "modes[0].L"),
    "string_entry": (json.dumps(_set(GOOD_GAINS, "modes[0].L[0][0]", "0.5")), "modes[0].L"),
    "bool_entry": (json.dumps(_set(GOOD_GAINS, "modes[1].T[0][0]", True)), "modes[1].T"),
    "huge_entry": (json.dumps(_set(GOOD_GAINS, "modes[0].L[0][0]", 1e308)), "1e+308"),
    "zeta_string": (json.dumps(_set(GOOD_GAINS, "zeta", "1")), "zeta"),
    "not_found": ("MISSING", "not found"),
}


@pytest.mark.parametrize("case", list(GAINS_CASES))
def test_gains_file(case, tmp_path, capsys):
    data, needle = GAINS_CASES[case]
    g = tmp_path / "gains.json"
    if data is None:
        g = Path("/dev/zero")
    elif data == "MISSING":
        g = tmp_path / "absent.json"
    elif isinstance(data, bytes):
        g.write_bytes(data)
    else:
        g.write_text(data)
    doc = _set(BASE, "observer", {"law": "fafe", "zeta": 0.0, "design": "file",
                                  "gains_file": str(g)})
    src = tmp_path / "s.toml"
    src.write_text(_toml(doc))
    _contract(tmp_path, ["simulate", src, "--out", tmp_path / "out"], needle, capsys)


def test_the_base_gains_file_is_valid():
    from mjftc.estimation.gains import gains_from_json

    gains_from_json(GOOD_GAINS)


# ------------------------------------------------------------------ command-line options
@pytest.fixture
def scen(tmp_path):
    src = tmp_path / "s.toml"
    src.write_text(_toml(BASE))
    return src


OPTION_CASES = {
    "simulate_horizon_1e9": (["simulate", "S", "--out", "O", "--horizon", "1e9"],
                             ["horizon", "memory"]),
    "simulate_horizon_nan": (["simulate", "S", "--out", "O", "--horizon", "nan"], "horizon"),
    "simulate_horizon_negative": (["simulate", "S", "--out", "O", "--horizon", "-1"],
                                  "horizon"),
    "simulate_horizon_short": (["simulate", "S", "--out", "O", "--horizon", "0.0001"],
                               "horizon"),
    "simulate_seed_beyond_64_bits": (["simulate", "S", "--out", "O", "--seed", str(2**70)],
                                     "64 bits"),
    "simulate_seed_negative": (["simulate", "S", "--out", "O", "--seed", "-1"], "seed"),
    "simulate_seed_not_int": (["simulate", "S", "--out", "O", "--seed", "x"], "--seed"),
    "simulate_unknown_observer": (["simulate", "S", "--out", "O", "--observer", "nope"],
                                  "--observer"),
    "simulate_unknown_option": (["simulate", "S", "--out", "O", "--bogus"], "--bogus"),
    "simulate_missing_out": (["simulate", "S"], "--out"),
    "simulate_out_is_file": (["simulate", "S", "--out", "FILE"], "not a directory"),
    "simulate_out_not_empty": (["simulate", "S", "--out", "FULL"], ["not empty", "--force"]),
    "montecarlo_runs_zero": (["montecarlo", "S", "--out", "O", "--runs", "0"], "--runs"),
    "montecarlo_runs_1e12_text": (["montecarlo", "S", "--out", "O", "--runs", "1e12"],
                                  "--runs"),
    "montecarlo_runs_1e12": (["montecarlo", "S", "--out", "O", "--runs", str(10**12)],
                             ["run(s)", "memory"]),
    "montecarlo_runs_beyond_64_bits": (["montecarlo", "S", "--out", "O", "--runs",
                                        str(2**70)], "--runs"),
    "montecarlo_seed_beyond_64_bits": (["montecarlo", "S", "--out", "O", "--runs", "10",
                                        "--seed", str(2**64)], "--seed"),
    "montecarlo_workers_1000": (["montecarlo", "S", "--out", "O", "--runs", "10", "--workers",
                                 "1000"], ["--workers 1000", "--force-workers"]),
    "montecarlo_chunk_zero": (["montecarlo", "S", "--out", "O", "--runs", "10", "--chunk",
                               "0"], "--chunk"),
    "montecarlo_bad_scheduler": (["montecarlo", "S", "--out", "O", "--runs", "10",
                                  "--scheduler", "not an address"], "malformed"),
    "montecarlo_not_empty": (["montecarlo", "S", "--out", "FULL", "--runs", "10"], "--resume"),
    "montecarlo_horizon_1e9": (["montecarlo", "BIG", "--out", "O", "--runs", "10"],
                               ["horizon", "memory"]),
    "unknown_command": (["simulat", "S"], "simulat"),
}


@pytest.mark.parametrize("case", list(OPTION_CASES))
def test_option(case, tmp_path, scen, capsys):
    args, needle = OPTION_CASES[case]
    (tmp_path / "FILE").write_text("x")
    (tmp_path / "FULL").mkdir()
    (tmp_path / "FULL" / "keep.txt").write_text("precious")
    big = tmp_path / "big.toml"
    big.write_text(_toml(_set(BASE, "simulation.horizon", 1e9)))
    names = {"S": scen, "O": tmp_path / "out", "FILE": tmp_path / "FILE",
             "FULL": tmp_path / "FULL", "BIG": big}
    _contract(tmp_path, [names.get(a, a) for a in args], needle, capsys)


# ------------------------------------------------------------------ campaign stores
@pytest.fixture(scope="module")
def store(tmp_path_factory):
    """A finished 20-run campaign of the base scenario (0.2 s: the linear example's kernel
    structure, which tests/test_campaign.py compiles)."""
    from mjftc.campaign.runner import run_campaign
    from mjftc.scenario.schema import scenario_from_dict

    out = tmp_path_factory.mktemp("store") / "mc"
    run_campaign(scenario_from_dict(copy.deepcopy(BASE), "base"), out, runs=20, chunk=10)
    return out


def _ledger_edit(f):
    def edit(d: Path):
        p = d / "ledger.json"
        p.write_text(f(p.read_text()))
    return edit


def _led_json(f):
    def g(text):
        d = json.loads(text)
        f(d)
        return json.dumps(d)
    return _ledger_edit(g)


STORE_CASES = {
    "no_ledger": (lambda d: (d / "ledger.json").unlink(), [], "no ledger.json"),
    "ledger_garbage": (_ledger_edit(lambda t: t[: len(t) // 2]), [], "ledger.json"),
    "ledger_undecodable": (lambda d: (d / "ledger.json").write_bytes(b"\xff\xfe"), [],
                           "ledger.json"),
    "ledger_other_format": (_led_json(lambda d: d.update(format="other/1")), [],
                            "another format"),
    "ledger_chunk_out_of_range": (_led_json(lambda d: d["completed"].append(7)), [],
                                  ["cannot be trusted", "chunk 7"]),
    "ledger_deep": (_ledger_edit(lambda t: "[" * 100_000 + "]" * 100_000), [], "ledger.json"),
    "store_metadata_missing": (lambda d: (d / "campaign.zarr" / "zarr.json").unlink(), [],
                               ["cannot be trusted", "zarr.json"]),
    "store_coordinate_truncated": (
        lambda d: (d / "campaign.zarr" / "time" / "c" / "0").write_bytes(b"x"), [],
        ["cannot be trusted", "time/c/0"]),
    "resume_other_seed": (lambda d: None, ["--seed", "99"], "seed"),
    "resume_other_runs": (lambda d: None, ["--runs-override", "30"], "runs"),
    "resume_other_scenario": (lambda d: None, ["--other-scenario"], "another scenario"),
}


@pytest.mark.parametrize("case", list(STORE_CASES))
def test_campaign_store(case, store, tmp_path, capsys):
    damage, extra, needle = STORE_CASES[case]
    d = tmp_path / "mc"
    shutil.copytree(store, d)
    damage(d)
    src = tmp_path / "s.toml"
    doc = BASE
    runs = "20"
    if "--other-scenario" in extra:
        doc, extra = _set(BASE, "simulation.horizon", 0.3), []
    if "--runs-override" in extra:
        runs, extra = extra[1], []
    src.write_text(_toml(doc))
    _contract(tmp_path, ["montecarlo", src, "--runs", runs, "--out", d, "--resume", *extra],
              needle, capsys, watch=d)


# ------------------------------------------------------------------ file systems
def _mount_tmpfs(where: Path, opts: str) -> str | None:
    """Mount a tmpfs on ``where``; None, or why it cannot (not root, no CAP_SYS_ADMIN)."""
    where.mkdir()
    if shutil.which("mount") is None:
        return "no mount command"
    p = subprocess.run(["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(where)],
                       capture_output=True, text=True)
    return None if p.returncode == 0 else f"mount -t tmpfs failed: {p.stderr.strip()}"


def _umount(where: Path):
    subprocess.run(["umount", "-l", str(where)], capture_output=True)


def test_out_on_a_read_only_file_system(tmp_path, scen, capsys):
    ro = tmp_path / "ro"
    why = _mount_tmpfs(ro, "ro,size=1m")
    if why:
        pytest.skip(why)
    try:
        _contract(tmp_path, ["simulate", scen, "--out", ro / "run"], ["read-only", "--out"],
                  capsys, watch=ro)
        _contract(tmp_path, ["montecarlo", scen, "--runs", "10", "--out", ro / "mc"],
                  ["read-only", "--out"], capsys, watch=ro)
    finally:
        _umount(ro)


def test_montecarlo_on_a_full_disk(tmp_path, scen, capsys):
    """A tmpfs too small for the store's metadata: one line, exit 2, nothing left there
    (the staging directory removed)."""
    full = tmp_path / "full"
    why = _mount_tmpfs(full, "size=16k")
    if why:
        pytest.skip(why)
    try:
        _contract(tmp_path, ["montecarlo", scen, "--runs", "10", "--out", full / "mc"],
                  ["no space", "--out"], capsys, watch=full)
    finally:
        _umount(full)
