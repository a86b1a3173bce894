"""The figure process (mjftc.report.painter) and the campaign's figures drawn by it: the
same bytes as drawn in the campaign's own process, results in order, errors reported, and
no process left behind when the parent ends or is killed. Each case runs in a fresh
interpreter: the painter is forked only from a process with one thread."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"),
                                reason="the painter forks (Linux only)")


def _python(code: str, **env) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300, env={**os.environ, **env})


def test_jobs_in_order_errors_reported_and_closed():
    r = _python("""
import json, math, os
from mjftc.report import painter
p = painter.start()
assert p is not None
jobs = [p.submit(math.sqrt, 16.0), p.submit(math.sqrt, -1.0), p.submit(os.getpid)]
child = p.result(jobs[2], 30)  # a later job's result first: the others are kept
out = [p.result(jobs[0], 30)]
try:
    p.result(jobs[1], 30)
except ValueError as e:  # the job's own exception
    out.append(str(e))
out.append(child != os.getpid())
p.close()
out.append(p._proc.exitcode)
print(json.dumps(out))
""")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout) == [4.0, "math domain error", True, 0]


def test_not_started_beside_threads_or_when_turned_off():
    r = _python("""
import threading, time
from mjftc.report import painter
t = threading.Thread(target=time.sleep, args=(2,)); t.start()
print(painter.start() is None)
""")
    assert r.stdout.split() == ["True"], r.stderr
    r = _python("from mjftc.report import painter; print(painter.start() is None)",
                MJFTC_FIGURE_PROCESS="0")
    assert r.stdout.split() == ["True"], r.stderr


def _child_jobs():
    """In a painter: three jobs in children of it (painter.in_child) started before any is
    waited for, their results in order."""
    import os

    from mjftc.report.painter import in_child

    waits = [in_child(os.getpid), in_child(int, "x"), in_child(os._exit, 3)]
    out = []
    for w in waits:
        try:
            out.append(w() != os.getpid())
        except (RuntimeError, ValueError) as e:
            out.append(type(e).__name__ + ": " + str(e)[:40])
    return out


def test_jobs_in_a_child_of_the_painter():
    """painter.in_child: a result from another process; an exception as its text; a child
    that dies as a RuntimeError; with threads in the painter, run there (no fork)."""
    r = _python("""
import json
from mjftc.report import painter
import test_painter as T
p = painter.start()
a = p.result(p.submit(T._child_jobs), 30)
print(json.dumps(a))
p.close()
""", PYTHONPATH=str(Path(__file__).parent))
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout)
    assert got[0] is True  # another process than the painter's
    assert got[1].startswith("RuntimeError: ValueError: invalid literal"), got
    assert got[2].startswith("RuntimeError: the painter's child process died"), got
    # with a thread beside it: in the painter itself (the pid test is False there), the
    # exception itself, and os._exit would end the painter: left out
    r = _python("""
import json, os, threading, time
from mjftc.report.painter import in_child
threading.Thread(target=time.sleep, args=(5,), daemon=True).start()
a = in_child(os.getpid)() == os.getpid()
try:
    in_child(int, "x")()
except ValueError:
    a = [a, "ValueError"]
print(json.dumps(a))
""")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout) == [True, "ValueError"]


def test_two_painters_each_end_when_closed():
    """Two painters at once (the campaign's store and figure processes): the second holds
    no end of the first's pipes, so the first ends when closed, the second still alive."""
    r = _python("""
import json
from mjftc.report import painter
a = painter.start(); b = painter.start()
a.close()
out = [a._proc.exitcode, b._proc.is_alive()]
b.close()
out.append(b._proc.exitcode)
print(json.dumps(out))
""")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout) == [0, True, 0]


@pytest.mark.parametrize("how", ["exit", "kill"])
def test_no_process_outlives_its_parent(how):
    """The parent ends without closing the painter (os._exit, as the console script ends,
    or SIGKILL): the painter reads end-of-file and exits."""
    code = """
import os, signal, sys, time
from mjftc.report import painter
p = painter.start()
print(p.result(p.submit(os.getpid), 30), flush=True)
if sys.argv[1] == "kill":
    os.kill(os.getpid(), signal.SIGKILL)
os._exit(0)
"""
    r = subprocess.run([sys.executable, "-c", code, how], capture_output=True, text=True,
                       timeout=120)
    child = int(r.stdout.split()[0])
    t0 = time.monotonic()
    while time.monotonic() - t0 < 10:
        try:
            os.kill(child, 0)
        except ProcessLookupError:
            break
        # a zombie until its parent (init) reaps it: gone for our purpose
        try:
            if Path(f"/proc/{child}/stat").read_text().split()[2] == "Z":
                break
        except OSError:
            break
        time.sleep(0.05)
    else:
        pytest.fail(f"painter {child} still running 10 s after its parent ended ({how})")


def test_campaign_figures_drawn_by_the_painter_are_the_same_bytes(tmp_path):
    """A small campaign in a fresh process (the painter draws all four figures: checked,
    and the campaign's process never imports matplotlib) and the same with
    MJFTC_FIGURE_PROCESS=0 (all drawn in the campaign's process)."""
    code = """
import sys
from pathlib import Path
from mjftc.report import campaign_figures as F, painter
used, here = [], []
start = painter.start
painter.start = lambda: used.append(start()) or used[-1]
# the figures drawn in this process (the painter's calls are in its own copy)
for name in ("_attitude_bands", "_error_bands", "_ise_histogram", "_mode_occupancy"):
    setattr(F, name, (lambda f: lambda *a: here.append(1) or f(*a))(getattr(F, name)))
F.run_campaign_with_figures("paper", Path(sys.argv[1]), runs=40, seed=3, chunk=16)
print(used[0] is not None, len(here), "matplotlib" in sys.modules)
"""
    a, b = tmp_path / "a", tmp_path / "b"
    ra = subprocess.run([sys.executable, "-c", code, str(a)], capture_output=True, text=True,
                        timeout=600)
    rb = subprocess.run([sys.executable, "-c", code, str(b)], capture_output=True, text=True,
                        timeout=600, env={**os.environ, "MJFTC_FIGURE_PROCESS": "0"})
    assert ra.returncode == 0 and rb.returncode == 0, ra.stderr + rb.stderr
    # with the painter, no figure was drawn in the campaign's process, nor matplotlib loaded
    assert ra.stdout.split() == ["True", "0", "False"], ra.stdout
    assert rb.stdout.split() == ["False", "4", "True"], rb.stdout
    names = sorted(p.name for p in (a / "figures").glob("*.png"))
    assert len(names) == 4
    for n in names:
        assert (a / "figures" / n).read_bytes() == (b / "figures" / n).read_bytes(), n


def test_a_painter_that_dies_at_once_changes_nothing(tmp_path):
    """The painter killed as soon as it is forked: the campaign makes its store and draws
    every figure itself; the same store files and figures as with a working painter."""
    code = """
import sys
from pathlib import Path
from mjftc.report import campaign_figures as F, painter
start = painter.start
def dead():
    p = start()
    p._proc.kill()
    p._proc.join()
    return p
if sys.argv[2] == "dead":
    painter.start = dead
F.run_campaign_with_figures("paper", Path(sys.argv[1]), runs=40, seed=3, chunk=16)
"""
    out = {}
    for how in ("dead", "alive"):
        out[how] = tmp_path / how
        r = subprocess.run([sys.executable, "-c", code, str(out[how]), how],
                           capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, r.stderr
    a, b = out["dead"], out["alive"]
    files = sorted(p.relative_to(a).as_posix() for p in a.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(b).as_posix() for p in b.rglob("*") if p.is_file())
    for f in files:
        if f.endswith(".png"):  # the figures: the same bytes
            assert (a / f).read_bytes() == (b / f).read_bytes(), f
        elif "/c/" in f:  # chunk files: the same data (Blosc's threads may store the
            # compressed blocks of a data chunk in another order: the same bytes decoded)
            assert _decoded((a / f).read_bytes()) == _decoded((b / f).read_bytes()), f


def _decoded(raw: bytes) -> bytes:
    """A data chunk's bytes decoded (Blosc), a coordinate's (zarr's codecs) as they are."""
    from numcodecs import Blosc

    try:
        return bytes(Blosc().decode(raw))
    except RuntimeError:
        return raw


def test_a_store_the_painter_cannot_make_is_the_same_one_line_error(tmp_path):
    """--out under a file: the painter's create_store fails; the campaign reports it as it
    does when it makes the store itself (one line, exit 2, nothing written)."""
    (tmp_path / "afile").write_text("")
    out = tmp_path / "afile" / "mc"
    got = []
    for v in ("1", "0"):
        r = subprocess.run([sys.executable, "-c", "from mjftc.cli import main; main()",
                            "montecarlo", "paper", "--runs", "10", "--out", str(out)],
                           capture_output=True, text=True, timeout=300,
                           env={**os.environ, "MJFTC_FIGURE_PROCESS": v})
        got.append((r.returncode, r.stderr))
    assert got[0] == got[1] and got[0][0] == 2, got
    assert len(got[0][1].strip().splitlines()) == 1 and "Traceback" not in got[0][1]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]
