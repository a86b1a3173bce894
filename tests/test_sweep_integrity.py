"""A sweep store the ledger vouches for is there: a committed (point, chunk) whose files
were deleted or truncated is recomputed by ``mjftc sweep --resume``, a sweep directory
that cannot be trusted is refused, a disk that fills up mid-sweep ends in one line, more
workers than cores need ``--force-workers``, and ``mjftc report`` of a damaged sweep says
to run it again with ``--resume``.

References: the uninterrupted sweep's store (compared array by array with numpy, and its
summary files), and the file system (which files exist, their sizes). Runs on test_sweep's
2-mode matrices scenario and its general kernel (no kernel of its own)."""

from __future__ import annotations

import errno
import json
import shutil
from pathlib import Path

import pytest
from test_sweep import _lin, _stores_equal, _write

from mjftc.campaign import executors
from mjftc.campaign import storage as st
from mjftc.campaign import sweep_store as ss
from mjftc.campaign.sweep import run_sweep
from mjftc.cli.app import run

RUNS, CHUNK = 40, 10
SET = "controller.kp=9,16"  # 2 points x 4 chunks


def _args(toml: Path, out: Path, *extra) -> list[str]:
    return ["sweep", str(toml), "--set", SET, "--runs", str(RUNS), "--chunk", str(CHUNK),
            "--out", str(out), *extra]


@pytest.fixture(autouse=True)
def _general_kernel(monkeypatch):
    monkeypatch.setenv("MJFTC_KERNEL_SPECIALIZE", "0")  # test_sweep's product sweep's kernel


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    d = tmp_path_factory.mktemp("sweepref")
    toml = _write(_lin(), d / "lin.toml")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MJFTC_KERNEL_SPECIALIZE", "0")
        assert run(_args(toml, d / "sw")) == 0
    return d / "sw"


def _copy(reference: Path, tmp_path: Path) -> Path:
    d = tmp_path / "sw"
    shutil.copytree(reference, d)
    return d


def test_ledger_records_every_point_chunk_file(reference):
    led = ss.open_sweep_ledger(reference)
    assert sorted(led.files) == [(p, c) for p in range(2) for c in range(RUNS // CHUNK)]
    root = reference / ss.STORE_NAME
    for (p, c), files in led.files.items():
        assert files, (p, c)
        for key, size in files.items():
            assert key.split("/")[1:4] == ["c", str(p), str(c)], key
            assert (root / key).stat().st_size == size
    # every file of the store is recorded (in a pair or in the empty store's base), but
    # point_status's data, which the summary rewrites
    on_disk = {f.relative_to(root).as_posix() for f in root.rglob("*") if f.is_file()}
    recorded = set(led.base) | {k for f in led.files.values() for k in f}
    assert on_disk - recorded == {"point_status/c/0"}
    assert recorded <= on_disk


@pytest.mark.parametrize("damage", ["delete", "truncate"])
def test_resume_recomputes_a_damaged_point_chunk(reference, tmp_path, capsys, damage):
    """One committed (point, chunk)'s files deleted (or truncated): --resume says how many
    runs it recomputes and ends equal to the sweep that was never damaged."""
    d = _copy(reference, tmp_path)
    led = ss.open_sweep_ledger(d)
    for key in led.files[1, 2]:
        f = d / ss.STORE_NAME / key
        if damage == "delete":
            f.unlink()
        else:
            f.write_bytes(f.read_bytes()[:3])
    capsys.readouterr()
    code = run(_args(reference.parent / "lin.toml", d, "--resume"))
    _, err = capsys.readouterr()
    assert code == 0, err
    assert "point 1 chunk 2" in err and "recomputing their 10 runs" in err, err
    _stores_equal(reference, d)
    led = ss.open_sweep_ledger(d)
    assert not ss.verify(d, led) and len(led.completed) == 8


@pytest.mark.parametrize("harm,needle", [
    ("base", "cannot be trusted as a sweep directory"),
    ("pair", "lists point 7 chunk 0"),
    ("ledger", "unreadable"),
])
def test_an_untrustworthy_sweep_directory_is_refused(reference, tmp_path, capsys, harm,
                                                      needle):
    """A coordinate of the store changed in size, a ledger that lists a point the sweep does
    not have, a ledger that is not JSON: one line with the reason, exit 2, nothing changed."""
    d = _copy(reference, tmp_path)
    if harm == "base":
        f = d / ss.STORE_NAME / "run" / "c" / "0"
        f.write_bytes(f.read_bytes() + b"\0")
    elif harm == "pair":
        led = json.loads((d / "ledger.json").read_text())
        led["completed"].append([7, 0])
        (d / "ledger.json").write_text(json.dumps(led))
    else:
        (d / "ledger.json").write_text("{" * 50)
    before = {f: f.read_bytes() for f in d.rglob("*") if f.is_file()}
    capsys.readouterr()
    code = run(_args(reference.parent / "lin.toml", d, "--resume"))
    _, err = capsys.readouterr()
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err, err
    assert needle in err, err
    assert {f: f.read_bytes() for f in d.rglob("*") if f.is_file()} == before


def test_disk_full_mid_sweep_is_one_line_and_resume_finishes(reference, tmp_path, capsys,
                                                            monkeypatch):
    """ENOSPC while writing the third (point, chunk): exit 2, one line saying what is
    committed and that --resume finishes; --resume then gives the uninterrupted sweep."""
    real = ss.write_point_chunk
    calls = []

    def full(*a):
        calls.append(a[2:4])
        if len(calls) == 3:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(*a)

    monkeypatch.setattr(ss, "write_point_chunk", full)
    d = tmp_path / "sw"
    toml = reference.parent / "lin.toml"
    capsys.readouterr()
    code = run(_args(toml, d))
    _, err = capsys.readouterr()
    # the size estimate printed before the sweep starts, then the error: one line
    plan, err = err.splitlines(keepends=True)
    assert code == 2 and plan.startswith("sweep: 2 points") and "Traceback" not in err, err
    assert "No space left on device while writing the sweep" in err, err
    assert "2 of 8 chunks (20 of 80 runs) are committed" in err and "--resume" in err, err
    monkeypatch.setattr(ss, "write_point_chunk", real)
    assert run(_args(toml, d, "--resume")) == 0
    _stores_equal(reference, d)


def test_more_workers_than_cores_needs_force_workers(reference, tmp_path, capsys,
                                                     monkeypatch):
    """On a (pretended) 1-core machine, --workers 2 is refused naming --force-workers; with
    it the sweep runs on 2 processes and stores what the in-process sweep stores."""
    monkeypatch.setattr(executors, "available_cores", lambda: 1)
    toml = reference.parent / "lin.toml"
    capsys.readouterr()
    assert run(_args(toml, tmp_path / "no", "--workers", "2")) == 2
    _, err = capsys.readouterr()
    assert err.count("\n") == 1 and "--workers 2" in err and "--force-workers" in err, err
    assert not (tmp_path / "no").exists()
    assert run(_args(toml, tmp_path / "sw", "--workers", "2", "--force-workers")) == 0
    _stores_equal(reference, tmp_path / "sw")


def test_library_force_workers(reference, tmp_path, monkeypatch):
    monkeypatch.setattr(executors, "available_cores", lambda: 1)
    with pytest.raises(st.UsageError, match="force_workers=True"):
        run_sweep(_lin(), tmp_path / "x", sets=[SET], runs=4, workers=2)


@pytest.mark.parametrize("damage", ["delete", "truncate", "garbage"])
def test_report_of_a_damaged_sweep_says_resume(reference, tmp_path, capsys, damage):
    """Without summary.json the page is computed from the store: a committed pair whose
    files are gone, cut short or overwritten with bytes of the same size gives one line
    that says to run the sweep again with --resume (and names the command)."""
    d = _copy(reference, tmp_path)
    (d / "summary.json").unlink()
    led = ss.open_sweep_ledger(d)
    key = max(led.files[0, 1])  # a trajectory's chunk file
    f = d / ss.STORE_NAME / key
    if damage == "delete":
        f.unlink()
    elif damage == "truncate":
        f.write_bytes(f.read_bytes()[:3])
    else:
        f.write_bytes(b"\xff" * f.stat().st_size)
    capsys.readouterr()
    code = run(["report", str(d)])
    _, err = capsys.readouterr()
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err, err
    assert "run the command again with --resume" in err and "--resume" in err, err
    assert f"--out {reference}" in err, err  # the command that made the store
    if damage != "garbage":
        assert "point 0 chunk 1" in err, err
    assert not (d / "report.html").exists()
