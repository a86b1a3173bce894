"""Importing and using the library changes nothing global: matplotlib's backend (a notebook
keeps its inline plots), pyplot unimported, the process's umask and environment untouched;
the BLAS thread count is the command line's to set."""

import os
import subprocess
import sys
import textwrap

CHILD = textwrap.dedent("""
    import os, sys
    import matplotlib
    matplotlib.rcParams["backend"] = "svg"  # a user's non-Agg choice
    umask = os.umask(0o027)
    os.umask(umask)
    import mjftc
    import mjftc.cli, mjftc.report.campaign_figures, mjftc.report.reproduce  # noqa: E401
    assert os.umask(umask) == umask, "importing mjftc changed the umask"
    res = mjftc.simulate("paper", seed=2, horizon=0.2)
    paths = res.plot(sys.argv[1])
    assert len(paths) == 4 and all(p.stat().st_size > 1000 for p in paths)
    assert "matplotlib.pyplot" not in sys.modules, "pyplot was imported"
    assert matplotlib.rcParams["backend"] == "svg", matplotlib.rcParams["backend"]
    assert matplotlib.get_backend() == "svg", matplotlib.get_backend()
    assert os.umask(umask) == umask, "writing the figures changed the umask"
    print("ok")
""")


def test_import_and_plot_leave_backend_pyplot_and_umask_alone(tmp_path):
    r = subprocess.run([sys.executable, "-c", CHILD, str(tmp_path / "figs")],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr


ENV_CHILD = textwrap.dedent("""
    import os, sys
    before = dict(os.environ)
    import mjftc
    assert dict(os.environ) == before, "import mjftc changed os.environ"
    assert "numpy" not in sys.modules, "import mjftc imported numpy"
    mjftc.simulate, mjftc.load_scenario  # the api, and with it numpy, the schema, the engine
    import mjftc.report.figures, mjftc.analysis.metrics, mjftc.campaign.runner  # noqa: E401
    assert "numpy" in sys.modules
    changed = {k for k in set(before) | set(os.environ) if before.get(k) != os.environ.get(k)}
    assert not changed, f"importing mjftc's modules changed os.environ: {sorted(changed)}"
    print("ok")
""")


def test_import_leaves_environment_alone():
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    r = subprocess.run([sys.executable, "-c", ENV_CHILD], capture_output=True, text=True,
                       timeout=600, env=env)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr


CLI_CHILD = textwrap.dedent("""
    import os, sys
    import mjftc.cli
    import numpy
    print(os.environ.get("OPENBLAS_NUM_THREADS"))
""")


def test_cli_sets_one_blas_thread_before_numpy():
    """``import mjftc.cli`` (the console script's import) asks for one BLAS thread before
    numpy is imported; a user's own setting wins."""
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    probe = "import sys, mjftc; assert 'numpy' not in sys.modules; " + CLI_CHILD
    r = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                       timeout=600, env=env)
    assert r.returncode == 0 and r.stdout.strip() == "1", r.stderr
    r = subprocess.run([sys.executable, "-c", CLI_CHILD], capture_output=True, text=True,
                       timeout=600, env={**env, "OPENBLAS_NUM_THREADS": "3"})
    assert r.returncode == 0 and r.stdout.strip() == "3", r.stderr


def test_cli_words_library_parameters_as_flags():
    from mjftc.cli.common import to_flags

    p = ("runs", "out", "seed", "resume", "observers", "dry_run")
    assert to_flags("runs=0: must be > 0", p) == "--runs 0: must be > 0"
    assert (to_flags("out=/a/b: exists; pass resume=True, or seed=3", p)
            == "--out /a/b: exists; pass --resume, or --seed 3")
    assert to_flags("observers: empty", p) == "--observers: empty"
    assert to_flags("dry_run=1", p) == "--dry-run 1"
    # only whole names, and only the command's own
    assert to_flags("a campaign of 20 runs, not 30; workers=2 chunk_runs=3", p) == \
        "a campaign of 20 runs, not 30; workers=2 chunk_runs=3"
    assert to_flags("try a smaller `dry_run` or `seed`, or `workers`", p) == \
        "try a smaller --dry-run or --seed, or `workers`"


def test_numerics_name_no_cli_flags():
    """The numerics' messages name parameters, not flags (``--margin``): the CLI words them."""
    import re
    from pathlib import Path

    import mjftc

    root = Path(mjftc.__file__).parent
    found = [f"{f.relative_to(root)}:{k}: {line.strip()}"
             for pkg in ("model", "design", "estimation", "control", "sim")
             for f in (root / pkg).rglob("*.py")
             for k, line in enumerate(f.read_text().splitlines(), 1)
             if re.search(r"(?<![\w-])--[a-z]", line)]
    assert not found, "\n".join(found)


def test_numerics_do_no_file_io():
    """model, design, estimation, control never open, read or write a file (scenario/ reads
    gains files and keeps the design cache, report/ writes)."""
    import re
    from pathlib import Path

    import mjftc

    root = Path(mjftc.__file__).parent
    pat = re.compile(r"\b(open\(|read_text|write_text|read_bytes|write_bytes|atomic_write|"
                     r"json\.load|json\.dump\(|np\.save|np\.load)")
    found = [f"{f.relative_to(root)}:{k}: {line.strip()}"
             for pkg in ("model", "design", "estimation", "control")
             for f in (root / pkg).rglob("*.py")
             for k, line in enumerate(f.read_text().splitlines(), 1) if pat.search(line)]
    assert not found, "\n".join(found)
