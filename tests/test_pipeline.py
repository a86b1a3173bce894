"""A large batch draws its later runs while the kernel runs the blocks already drawn
(sim/kernel/pipeline.py): the same bits as drawing every run first, every block once, and
an error in a block or in the draws re-raised with no thread left running."""

import sys
import threading
import time

import numba
import numpy as np
import pytest
from test_flight import randomised_matrices

from mjftc.scenario.assemble import build_problem
from mjftc.scenario.schema import ModeInformation, Sensors, resolve_scenario
from mjftc.sim import engine as E
from mjftc.sim.kernel.pipeline import run_segments


def _arrays(res) -> dict:
    out = {k: v for k, v in vars(res).items() if isinstance(v, np.ndarray)}
    for k, v in (res.plant or {}).items():
        if isinstance(v, np.ndarray):
            out[f"plant.{k}"] = v
    out["path_times"] = np.concatenate([p.times for p in res.paths])
    out["path_modes"] = np.concatenate([p.modes for p in res.paths])
    return out


def _paper_1s(**over):
    sc = resolve_scenario("paper")
    sc.simulation.horizon = 1.0
    for k, v in over.items():
        setattr(sc, k, v)
    return sc


@pytest.mark.parametrize("case", ["paper", "paper-imu-delayed", "matrices-per-run"])
def test_pipelined_batch_equals_the_batch_drawn_first(case, monkeypatch):
    """777 runs (segments of 32, 32, 64, 128, 256 and 265 runs, the last block partial):
    every array of the result, the believed modes and the sampled paths identical to the
    same batch with all draws made before the kernel; on the paper, on the paper flown with
    an IMU, a 2-sample measurement delay and the mode told 20 ms late, and on a matrices
    plant with per-run signal parameters, a random initial mode and a spread x0."""
    sc = {"paper": lambda: _paper_1s(),
          "paper-imu-delayed": lambda: _paper_1s(
              sensors=Sensors(model="imu", delay_samples=2),
              mode_information=ModeInformation(kind="delayed", delay=0.02)),
          "matrices-per-run": randomised_matrices}[case]()
    pb = build_problem(sc)
    R = 777
    assert E._first_segment(R, None) == E.FIRST_SEGMENT < R or numba.get_num_threads() == 1
    piped = _arrays(E.simulate_problem(pb, seed=5, runs=R, engine="kernel", record_every=3))
    monkeypatch.setattr(E, "PIPELINE_MIN_RUNS", 10**9)
    assert E._first_segment(R, None) == R
    first = _arrays(E.simulate_problem(pb, seed=5, runs=R, engine="kernel", record_every=3))
    assert piped.keys() == first.keys()
    for k in first:
        np.testing.assert_array_equal(piped[k], first[k], err_msg=k)


def _segments(nblocks, sizes, log, fail_after=None):
    b0 = 0
    for j, size in enumerate(sizes):
        if fail_after is not None and j == fail_after:
            raise RuntimeError("a draw failed")
        time.sleep(0.002)  # the draws of this segment
        b1 = min(nblocks, b0 + size)
        log.append(("drawn", b1))
        yield b0, b1, (j,)
        b0 = b1
    assert b0 == nblocks


@pytest.mark.parametrize("threads", [1, 2])
def test_every_block_runs_once_with_its_segments_arguments_after_its_draws(threads):
    """Blocks 0..36 in segments of 2, 2, 4, 8, 16, 5: each block once, with the arguments
    of its segment, never before its segment is drawn; on one thread in order."""
    seen, log, lock = [], [], threading.Lock()

    def block(b, seg):
        with lock:
            upto = max((x[1] for x in log), default=0)
            seen.append((b, seg, upto))
        time.sleep(0.001)

    sizes = [2, 2, 4, 8, 16, 5]
    starts = np.cumsum([0] + sizes)
    old = numba.get_num_threads()
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    try:
        run_segments(block, _segments(37, sizes, log), 37)
    finally:
        numba.set_num_threads(old)
    assert sorted(b for b, _, _ in seen) == list(range(37))
    for b, seg, upto in seen:
        assert starts[seg] <= b < starts[seg + 1]
        assert b < upto  # its segment was drawn
    if threads == 1:
        assert [b for b, _, _ in seen] == list(range(37))


def test_a_block_error_is_reraised_and_the_other_threads_stop():
    calls = []

    def block(b, seg):
        calls.append(b)
        time.sleep(0.002)
        if b == 3:
            raise ValueError("block 3")

    with pytest.raises(ValueError, match="block 3"):
        run_segments(block, _segments(40, [2, 2, 4, 8, 16, 8], []), 40)
    assert len(calls) < 40
    assert not [t for t in threading.enumerate() if t.name.startswith("mjftc-block")]


def test_a_draw_error_is_reraised_after_the_running_blocks_and_the_interval_restored():
    before = sys.getswitchinterval()
    calls = []

    def block(b, seg):
        calls.append(b)
        time.sleep(0.002)

    with pytest.raises(RuntimeError, match="a draw failed"):
        run_segments(block, _segments(40, [2, 2, 4, 8, 16, 8], [], fail_after=2), 40)
    assert set(calls) <= {0, 1, 2, 3}  # only blocks whose draws were made
    assert not [t for t in threading.enumerate() if t.name.startswith("mjftc-block")]
    assert sys.getswitchinterval() == before


def test_the_rotor_vehicle_draws_each_run_once(monkeypatch):
    """simulate_problem hands a rotor problem to its own engine before drawing (it drew
    every run twice before: once here, once there)."""
    sc = resolve_scenario("qdrone-rotors")
    sc.simulation.horizon = 0.5
    pb = build_problem(sc)
    calls = []
    own = type(pb).draw_run

    def counted(self, seed, run, **kw):
        calls.append(run)
        return own(self, seed, run, **kw)

    monkeypatch.setattr(type(pb), "draw_run", counted)
    E.simulate_problem(pb, seed=1, runs=3, engine="kernel", record_every=50)
    assert sorted(calls) == [0, 1, 2]


def test_concurrent_batches_restore_the_switch_interval():
    """Three threads each running segments at once (a Dask worker's threads), started and
    ended in staggered order: the interval is short while any draws, and the process's own
    once the last one is done."""
    before = sys.getswitchinterval()
    seen = []

    def block(b, seg):
        time.sleep(0.001)

    def one(delay):
        time.sleep(delay)

        def segs():
            for j in range(4):
                time.sleep(0.003)
                seen.append(sys.getswitchinterval())
                yield 2 * j, 2 * j + 2, (j,)

        run_segments(block, segs(), 8)

    threads = [threading.Thread(target=one, args=(d,)) for d in (0.0, 0.004, 0.009)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert seen and max(seen) <= min(before, 2e-4)
    assert sys.getswitchinterval() == before
