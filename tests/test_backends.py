"""Issue 16: the engine that serves a run (compiled kernel or numpy reference loop), the
background compile, and the general kernel that no value edit recompiles.

The reference loop (mjftc.sim.reference) is written independently of the kernel; here the
two are compared through the same entry point, ``simulate_problem(engine=...)``, on the
structures the rest of the suite compiles (no new compile)."""

import os
import pickle
import subprocess
import sys
import time

import numpy as np
import pytest
from conftest import matrices_scenario

import mjftc.sim.engine as E
from mjftc.errors import UsageError
from mjftc.scenario.assemble import build_problem
from mjftc.sim.kernel import background as bg

FIELDS = ("x", "xhat", "g", "ghat", "u")


def _agree(a, b, tol=1e-9):
    for k in FIELDS:
        np.testing.assert_allclose(getattr(a, k), getattr(b, k), rtol=0, atol=tol, err_msg=k)
    np.testing.assert_array_equal(a.mode, b.mode)
    np.testing.assert_array_equal(a.diverged, b.diverged)
    np.testing.assert_array_equal(a.div_step, b.div_step)
    np.testing.assert_array_equal(a.div_state, b.div_state)


@pytest.mark.parametrize("record_every", [1, 7])
def test_reference_engine_equals_kernel_on_switching_runs(record_every):
    """Three runs with mode switches and signals, decimated records included."""
    pb = build_problem(matrices_scenario(channels={"g": ["0.3*sin(5*t)", "0"],
                                                   "f": ["0", "0.1"]}))
    ker = E.simulate_problem(pb, seed=2, runs=[0, 5, 9], record_every=record_every,
                             engine="kernel")
    ref = E.simulate_problem(pb, seed=2, runs=[0, 5, 9], record_every=record_every,
                             engine="reference")
    assert ker.engine == "kernel" and ref.engine == "reference"
    assert sum(len(p.times) for p in ref.paths) > 3  # the runs do switch
    np.testing.assert_array_equal(ker.t, ref.t)
    _agree(ker, ref)


def test_reference_engine_flags_divergence_like_the_kernel():
    sc = matrices_scenario(controller={"law": "pd", "kp": 9.0, "kd": 6.0},
                           simulation={"horizon": 2.0, "divergence_bound": 5.0},
                           channels={"g": ["40*t", "0"], "f": ["0", "0"]})
    sc.observer.poles = [-40.0, -45, -50, -55, -1.0, -1.2]
    pb = build_problem(sc)
    ker = E.simulate_problem(pb, seed=0, engine="kernel")
    ref = E.simulate_problem(pb, seed=0, engine="reference")
    assert ker.diverged[0] and 0 < ker.div_step[0] < pb.nsteps
    k = int(ker.div_step[0])
    # before the step where it left the bound the two agree; from there both are NaN
    for name in FIELDS:
        a, b = getattr(ker, name)[0], getattr(ref, name)[0]
        np.testing.assert_allclose(a[:k], b[:k], rtol=1e-9, atol=1e-9, err_msg=name)
        assert np.isnan(b[k:]).all()
    assert (ref.div_step, ref.div_state) == (ker.div_step, ker.div_state)


def test_paper_reference_engine_equals_kernel(paper):
    pb = build_problem(paper)
    _agree(E.simulate_problem(pb, seed=3, engine="kernel"),
           E.simulate_problem(pb, seed=3, engine="reference"))


def test_auto_serves_a_new_structure_from_the_reference_loop(monkeypatch):
    """Not compiled: the reference loop, and one background compile started; the answer is
    kept for the process (a comparison never mixes engines); large batches take the
    kernel; a compiled structure takes the kernel."""
    pb = build_problem(matrices_scenario())
    st = E.structure(pb)[0]
    started = []
    monkeypatch.setattr(bg, "compile_in_background", lambda p, s: started.append(s.key))
    monkeypatch.setattr(E, "_DECIDED", {})
    monkeypatch.setattr(E, "is_compiled", lambda s: False)
    assert E.choose_engine(pb, 1, "auto") == "reference"
    monkeypatch.setattr(E, "is_compiled", lambda s: True)  # compiled meanwhile
    assert E.choose_engine(pb, 1, "auto") == "reference"  # still: one engine per process
    assert started == [st.key]
    assert E.choose_engine(pb, E.SERVE_RUNS + 1, "auto") == "kernel"
    monkeypatch.setattr(E, "_DECIDED", {})
    assert E.choose_engine(pb, 1, "auto") == "kernel"
    assert started == [st.key]
    assert E.choose_engine(pb, 1, "reference") == "reference"
    with pytest.raises(UsageError, match="engine = 'fast'.*auto, kernel, reference"):
        E.choose_engine(pb, 1, "fast")


def test_background_lock_is_exclusive_and_a_stale_one_is_taken_over(tmp_path):
    lock = tmp_path / "k" / ".compiling-x"
    assert bg._take_lock(lock)
    assert not bg._take_lock(lock)  # a compile is running
    old = time.time() - bg.STALE_S - 10
    os.utime(lock, (old, old))
    assert bg._take_lock(lock)  # its process was killed


def _capture_popen(tmp_path, monkeypatch, paper):
    """compile_in_background of the paper's structure with Popen replaced by a recorder:
    (problem, structure, the recorded (cmd, kwargs) calls)."""
    pb = build_problem(paper)
    st = E.structure(pb)[0]
    monkeypatch.setenv("MJFTC_BACKGROUND_COMPILE", "1")
    monkeypatch.setattr(bg, "_STARTED", set())
    monkeypatch.setattr(bg, "lock_path", lambda s: tmp_path / f".compiling-{s.key}")
    calls = []

    class FakePopen:
        def __init__(self, cmd, **kw):
            calls.append((cmd, kw))

    monkeypatch.setattr(subprocess, "Popen", FakePopen)
    assert bg.compile_in_background(pb, st)
    return pb, st, calls


def test_background_compile_process_runs_the_job_and_cleans_up(tmp_path, monkeypatch, paper):
    """The detached process: its job file holds the problem; run for real on a structure
    the suite has compiled (so it loads rather than compiles), it exits 0 and removes the
    job and the lock. compile_in_background starts it once per structure."""
    pb, st, calls = _capture_popen(tmp_path, monkeypatch, paper)
    assert not bg.compile_in_background(pb, st)  # once per structure and process
    (cmd, kw), = calls
    assert cmd[:3] == [sys.executable, "-m", "mjftc.sim.kernel.background"]
    assert kw["start_new_session"] and kw["env"]["MJFTC_BACKGROUND_COMPILE"] == "0"
    job = cmd[3]
    with open(job, "rb") as fh:
        spec = pickle.load(fh)
    assert E.structure(spec["problem"])[0].key == st.key
    monkeypatch.undo()
    E.simulate_problem(pb, seed=0, engine="kernel")  # compiled in the suite's cache
    # the lock where the process's own engine looks for one (a compile running): it must
    # not wait for its own lock, and removes it at the end
    real_lock = bg.lock_path(st)
    real_lock.touch()
    spec["lock"] = str(real_lock)
    with open(job, "wb") as fh:
        pickle.dump(spec, fh)
    try:
        out = subprocess.run([sys.executable, "-m", "mjftc.sim.kernel.background", job],
                             capture_output=True, text=True, timeout=120)
    finally:
        real_lock.unlink(missing_ok=True)
    assert out.returncode == 0, out.stderr
    assert not os.path.exists(job)


def _autogroup() -> str:
    """This process's autogroup line ("/autogroup-540 nice 0"), or "" where there is none."""
    try:
        return open("/proc/self/autogroup").read().strip()
    except OSError:
        return ""


# the compiling process's own entry point, on a job that does not exist (it fails at once,
# after lowering its priority), then what the kernel says of that process
_PROBE = """
import os, runpy, sys
sys.argv = ["background", "/nonexistent/job.pkl"]
try:
    runpy.run_module("mjftc.sim.kernel.background", run_name="__main__")
except BaseException:
    pass
print(os.getpriority(os.PRIO_PROCESS, 0))
print(os.getsid(0) == os.getpid())
ag = "/proc/self/autogroup"
print(open(ag).read().strip() if os.path.exists(ag) else "none")
"""


@pytest.mark.skipif(sys.platform != "linux", reason="scheduling groups are Linux's")
def test_background_compile_runs_at_the_lowest_priority_in_its_own_scheduling_group(
        tmp_path, monkeypatch, paper):
    """The compiling process started as compile_in_background starts it (its Popen options,
    replayed on a probe that runs the process's entry point): nice 19, a session of its own,
    and (with autogroups) that session's group at nice 19 too. Nice alone does not lower a
    new session's group, which then took half the cores from the user's foreground work."""
    pb, st, calls = _capture_popen(tmp_path, monkeypatch, paper)
    monkeypatch.undo()
    (cmd, kw), = calls
    os.unlink(cmd[3])
    kw = {k: v for k, v in kw.items() if k not in ("stdout", "stderr", "stdin")}
    out = subprocess.run([cmd[0], "-c", _PROBE], capture_output=True, text=True,
                         timeout=60, check=True, **kw)
    prio, leader, group = out.stdout.splitlines()
    assert int(prio) == 19
    assert leader == "True"
    mine = _autogroup()
    # The file exists but reads empty where the kernel has autogroups off or the process is
    # in a task group that is not an autogroup (a container's cgroup, as on CI): nothing to
    # compare there, the process's nice is what counts.
    if mine and group not in ("none", ""):
        assert group.split()[0] != mine.split()[0]  # a group of its own
        assert group.split()[-1] == "19", group


@pytest.mark.skipif(not _autogroup(), reason="no autogroups")
def test_the_compiling_process_leaves_its_callers_scheduling_group_alone():
    """Run in the caller's session (as the suite's own tests run its entry point), the
    process lowers only itself: the group it shares with the caller keeps its nice."""
    before = _autogroup().split()
    out = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True,
                         timeout=60, check=True)
    prio, leader, group = out.stdout.splitlines()
    assert int(prio) == 19 and leader == "False"
    assert group.split() == before
    assert _autogroup().split() == before


def test_general_kernel_runs_value_edits_that_change_the_entry_pattern():
    """A value edit that makes B equal in both modes and zeroes part of A runs on the
    kernel compiled for the original values (same key) and matches the reference loop."""
    sc = matrices_scenario()
    sc.plant.B = [sc.plant.B[0], sc.plant.B[0]]
    A = np.array(sc.plant.A, float)
    A[1, 2, 1] = 0.0
    sc.plant.A = A.tolist()
    pb = build_problem(sc)
    assert E.structure(pb)[0].key == E.structure(build_problem(matrices_scenario()))[0].key
    _agree(E.simulate_problem(pb, seed=1, runs=[0, 1], engine="kernel"),
           E.simulate_problem(pb, seed=1, runs=[0, 1], engine="reference"))


def test_a_foreground_kernel_waits_for_a_running_background_compile(tmp_path, monkeypatch):
    """While a fresh lock exists the foreground waits (then loads what the background
    compiled); a stale lock (a killed compile) is not waited for."""
    lock = tmp_path / ".compiling-k"
    monkeypatch.setattr(bg, "lock_path", lambda s: lock)
    assert not bg.wait_for(None)  # no lock: no wait
    lock.touch()
    import threading

    threading.Timer(0.6, lock.unlink).start()
    assert bg.wait_for(None, poll=0.05)
    assert not lock.exists()  # it returned once the compile ended, not before
    lock.touch()
    old = time.time() - bg.STALE_S - 1
    os.utime(lock, (old, old))
    assert not bg.wait_for(None)


def test_campaign_takes_the_specialised_kernel_only_when_compiled(monkeypatch, paper):
    """Decided once before any chunk: compiled -> specialised; not compiled -> general, and
    the specialised one compiles in the background after the campaign; a Dask cluster ->
    general, nothing compiled."""
    import mjftc.campaign.runner as R
    import mjftc.sim.kernel.codegen as C

    pb = build_problem(paper)
    started = []
    monkeypatch.setattr(bg, "compile_in_background", lambda p, s: started.append(s))
    monkeypatch.delenv("MJFTC_KERNEL_SPECIALIZE", raising=False)
    monkeypatch.setattr(C, "is_compiled", lambda s: s.specialized)
    assert R._specialized(pb, None) and not started
    assert not R._specialized(pb, "tcp://127.0.0.1:1")
    monkeypatch.setattr(C, "is_compiled", lambda s: False)
    assert not R._specialized(pb, None) and not started  # nothing during the campaign
    R._compile_specialized_later(pb, "tcp://127.0.0.1:1")
    assert not started
    R._compile_specialized_later(pb, None)  # after it
    (st,) = started
    assert st.specialized and st == E.structure(pb, specialize=True)[0]
    seen = []
    real = E.simulate_problem

    def spy(*a, **k):
        seen.append(k.get("specialize"))
        return real(*a, **{**k, "specialize": False})

    monkeypatch.setattr(E, "simulate_problem", spy)
    from mjftc.campaign.runner import _canonical, _metric_names

    sc, text, h = _canonical(paper)
    R.compute_chunk(text, sc.base_dir, h, 1, 0, 2, 10, _metric_names(pb), True, 0)
    assert seen == [True]
