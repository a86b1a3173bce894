"""Importing and using the library changes nothing global: matplotlib's backend (a notebook
keeps its inline plots), pyplot unimported, the process's umask untouched."""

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
