"""A campaign store the ledger vouches for is there: damaged chunks are recomputed by
--resume, a store that cannot be trusted is refused, a disk that fills up mid-campaign
ends in one line, stale staging directories are removed, and SIGKILLs at random moments
resume to the uninterrupted store bit for bit.

References: the uninterrupted store of the same campaign (another process, compared
array by array with numpy), and the file system (which files exist)."""

from __future__ import annotations

import copy
import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import tomli_w
import xarray as xr
from test_bad_input_catalogue import BASE

from mjftc.campaign import storage as st
from mjftc.campaign.runner import run_campaign
from mjftc.cli.app import run
from mjftc.scenario.schema import scenario_from_dict

MJFTC = str(Path(sys.executable).parent / "mjftc")
RUNS, CHUNK = 60, 10


def _scenario():
    return scenario_from_dict(copy.deepcopy(BASE), "base")


def _equal(a: Path, b: Path):
    da = xr.open_zarr(a / "campaign.zarr", consolidated=True).load()
    db = xr.open_zarr(b / "campaign.zarr", consolidated=True).load()
    assert set(da.data_vars) == set(db.data_vars)
    for v in da.data_vars:
        x, y = da[v].values, db[v].values
        assert x.shape == y.shape and np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), v
    sa = json.loads((a / "summary.json").read_text())
    sb = json.loads((b / "summary.json").read_text())
    sa.pop("command"), sb.pop("command")
    assert sa == sb


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("ref") / "mc"
    run_campaign(_scenario(), out, runs=RUNS, chunk=CHUNK)
    return out


def test_ledger_records_every_chunk_file(reference):
    led = st.open_ledger(reference)
    assert sorted(led.files) == list(range(RUNS // CHUNK))
    root = reference / "campaign.zarr"
    for c, files in led.files.items():
        assert files, c
        for key, size in files.items():
            assert key.split("/")[1:3] == ["c", str(c)]
            assert (root / key).stat().st_size == size
    # every file of the store is recorded: in a chunk or in the empty store's base
    on_disk = {p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file()}
    recorded = set(led.base) | {k for f in led.files.values() for k in f}
    assert on_disk == recorded


@pytest.mark.parametrize("damage", ["delete", "truncate"])
def test_resume_recomputes_damaged_chunks(reference, tmp_path, capsys, damage):
    """The issue's silent data loss: one committed chunk's data files deleted (or
    truncated); --resume says how many runs it recomputes and ends equal to the store
    that was never damaged."""
    d = tmp_path / "mc"
    shutil.copytree(reference, d)
    led = st.open_ledger(d)
    for key in led.files[2]:
        f = d / "campaign.zarr" / key
        if damage == "delete":
            f.unlink()
        else:
            f.write_bytes(f.read_bytes()[:3])
    src = tmp_path / "s.toml"
    src.write_text(tomli_w.dumps(BASE))
    capsys.readouterr()
    code = run(["montecarlo", str(src), "--runs", str(RUNS), "--chunk", str(CHUNK), "--out",
                str(d), "--resume"])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert "recomputing their 10 runs" in err and "chunk 2" in err, err
    _equal(reference, d)
    assert not st.verify(d, st.open_ledger(d))


def test_disk_full_mid_campaign_is_one_line_and_resume_finishes(reference, tmp_path,
                                                                  capsys, monkeypatch):
    """ENOSPC while writing the third chunk: exit 2, one line saying what is committed and
    that --resume finishes; --resume then gives the uninterrupted store."""
    real = st.write_chunk
    calls = []

    def full(group, lay, c, data):
        calls.append(c)
        if len(calls) == 3:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(group, lay, c, data)

    monkeypatch.setattr(st, "write_chunk", full)
    src = tmp_path / "s.toml"
    src.write_text(tomli_w.dumps(BASE))
    d = tmp_path / "mc"
    capsys.readouterr()
    code = run(["montecarlo", str(src), "--runs", str(RUNS), "--chunk", str(CHUNK),
                "--out", str(d)])
    _, err = capsys.readouterr()
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err, err
    assert "No space left on device" in err and "2 of 6 chunks (20 of 60 runs)" in err, err
    assert "--resume" in err, err
    monkeypatch.setattr(st, "write_chunk", real)
    assert run(["montecarlo", str(src), "--runs", str(RUNS), "--out", str(d),
                "--resume"]) == 0
    _equal(reference, d)


def test_stale_staging_directory_is_removed_by_the_next_run(tmp_path):
    """A staging directory of a killed process (a pid that no longer runs) beside --out
    is removed when the next run stages; one of a live process is left alone."""
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()  # a pid that has exited
    dead = tmp_path / f".mc.{p.pid}-0123456789ab.staging"
    live = tmp_path / f".mc.{os.getppid()}-0123456789ab.staging"
    for s in (dead, live):
        (s / "campaign.zarr").mkdir(parents=True)
    run_campaign(_scenario(), tmp_path / "mc", runs=10, chunk=10)
    assert not dead.exists() and live.exists()
    assert sorted(x.name for x in tmp_path.iterdir()) == sorted(["mc", live.name])


# ------------------------------------------------------------------ kill tests
def _kill_at(args, delay: float, watch: Path) -> None:
    """Start the console script, SIGKILL it ``delay`` s after its output directory (or a
    staging directory beside it) appears: the moments that matter (store creation, chunk
    writes, ledger commits, the summary, the figures) come after the imports."""
    p = subprocess.Popen([MJFTC, *map(str, args)], stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL, start_new_session=True)
    t0 = time.monotonic()
    while p.poll() is None and time.monotonic() - t0 < 120:
        if any(x.name.startswith(watch.name) or x.name.startswith(f".{watch.name}.")
               for x in watch.parent.iterdir()):
            break
        time.sleep(0.001)
    time.sleep(delay)
    if p.poll() is None:
        os.killpg(p.pid, signal.SIGKILL)
    p.wait()


@pytest.mark.skipif(shutil.which(MJFTC) is None, reason="console script not installed")
def test_ten_sigkills_at_random_moments_resume_bit_for_bit(reference, tmp_path):
    """10 SIGKILLs at seeded random moments of a campaign, each resumed (in this process)
    to the uninterrupted store, bit for bit; no staging directory left behind."""
    src = tmp_path / "s.toml"
    src.write_text(tomli_w.dumps(BASE))
    # how long the campaign runs once its directory appears (the window to kill in)
    probe = tmp_path / "probe"
    t0 = time.monotonic()
    r = subprocess.run([MJFTC, "montecarlo", str(src), "--runs", str(RUNS), "--chunk",
                        str(CHUNK), "--out", str(probe)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    window = max(0.2, time.monotonic() - t0)
    rng = np.random.default_rng(15)
    delays = np.sort(rng.uniform(0.0, 0.5 * window, 10))
    stages = []
    for k, delay in enumerate(delays):
        out = tmp_path / f"k{k}"
        _kill_at(["montecarlo", src, "--runs", RUNS, "--chunk", CHUNK, "--out", out],
                 float(delay), out)
        led = out / "ledger.json"
        stages.append(len(json.loads(led.read_text())["completed"]) if led.exists() else -1)
        code = run(["montecarlo", str(src), "--runs", str(RUNS), "--chunk", str(CHUNK),
                    "--out", str(out)] + (["--resume"] if out.exists() else []))
        assert code == 0, (k, delay)
        _equal(reference, out)
    assert not [x for x in tmp_path.iterdir() if x.name.endswith(".staging")]
    print("chunks committed at each kill (-1: before the store):", stages)


def test_stale_temporary_file_is_removed_by_the_next_write(tmp_path):
    """A temporary file of a killed writer (``.NAME.<pid>-<random>.tmp``) beside a file is
    removed when the file is next written; one of this process (a write in progress) and
    files of other names are left alone."""
    from mjftc.io import atomic_write_text

    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    dead = tmp_path / f".summary.json.{p.pid}-0123456789ab.tmp"
    mine = tmp_path / f".summary.json.{os.getpid()}-0123456789ab.tmp"
    other = tmp_path / f".ledger.json.{p.pid}-0123456789ab.tmp"
    for f in (dead, mine, other):
        f.write_text("half")
    atomic_write_text(tmp_path / "summary.json", "{}\n")
    assert not dead.exists() and mine.exists() and other.exists()
    assert (tmp_path / "summary.json").read_text() == "{}\n"


@pytest.mark.parametrize("damage", ["delete", "garbage"])
def test_report_of_a_damaged_campaign_says_resume(reference, tmp_path, capsys, damage):
    """Without summary.json the page is computed from the store: a committed chunk's file
    gone (the ledger's sizes tell) or overwritten with bytes of the same size (the decoder
    tells) gives one line that says to run the campaign again with --resume."""
    d = tmp_path / "mc"
    shutil.copytree(reference, d)
    (d / "summary.json").unlink()
    f = d / "campaign.zarr" / max(st.open_ledger(d).files[3])  # a trajectory's chunk file
    if damage == "delete":
        f.unlink()
    else:
        f.write_bytes(b"\xff" * f.stat().st_size)
    capsys.readouterr()
    code = run(["report", str(d)])
    _, err = capsys.readouterr()
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err, err
    assert "run the command again with --resume to recompute it: mjftc montecarlo" in err, err
    if damage == "delete":
        assert "1 committed chunk(s) have missing or damaged files (chunk 3)" in err, err
    assert not (d / "report.html").exists()


def test_store_attributes_read_without_zarr_equal_zarrs(reference, tmp_path):
    """storage.read_attrs (the campaign's summary and figures read the store's attributes
    with it, not importing zarr) against zarr's own reading; a damaged or missing group
    file is an error, not an empty dictionary."""
    import zarr

    root = reference / st.STORE_NAME
    want = dict(zarr.open_group(str(root), mode="r", zarr_format=3).attrs)
    assert st.read_attrs(root) == want and "scenario_toml" in want
    bad = tmp_path / "bad"
    bad.mkdir()
    with pytest.raises(OSError):
        st.read_attrs(bad)
    (bad / "zarr.json").write_text('{"node_type": "array", "attributes": {}}')
    with pytest.raises(ValueError, match="not the metadata of a zarr group"):
        st.read_attrs(bad)
    (bad / "zarr.json").write_text("{")
    with pytest.raises(ValueError):
        st.read_attrs(bad)
