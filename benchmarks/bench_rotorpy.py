"""One 10 s qdrone-rotors run at 1 kHz on RotorPy (mjftc rotorpy's loop) beside our engine's
time for the same run (``simulate_problem``: today the numpy reference loop, which is what
the engine runs for this plant kind until its kernel code lands; the compiled kernel then).
Also the part of the RotorPy run that is RotorPy's own ``Multirotor.step`` (solve_ivp over
each 1 ms interval). Medians of several repeats, seed 1, run 0, the packaged scenario
(IMU sensors, mode learnt 50 ms late).

    python benchmarks/bench_rotorpy.py [--repeats 3] [--vehicle ours]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import statistics
import time


def main():
    from mjftc.api import prepare
    from mjftc.integrations import rotorpy as rp
    from mjftc.sim.engine import choose_engine, simulate_problem

    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--vehicle", default="ours")
    a = ap.parse_args()
    sc, pb, veh = rp.rotorpy_problem("qdrone-rotors", a.vehicle)
    _, pb_ours = prepare("qdrone-rotors")
    cls = rp.faulty_multirotor_class()
    spent = [0.0]
    step = cls.step

    def timed_step(self, state, control, t_step):
        t0 = time.perf_counter()
        try:
            return step(self, state, control, t_step)
        finally:
            spent[0] += time.perf_counter() - t0

    cls.step = timed_step
    t_rp, t_step, t_ours, c_rp, c_ours = [], [], [], [], []
    for _ in range(a.repeats):
        spent[0] = 0.0
        t0, c0 = time.perf_counter(), time.process_time()
        rp.rotorpy_run(pb, veh, seed=1)
        t_rp.append(time.perf_counter() - t0)
        c_rp.append(time.process_time() - c0)
        t_step.append(spent[0])
        t0, c0 = time.perf_counter(), time.process_time()
        simulate_problem(pb_ours, seed=1)
        t_ours.append(time.perf_counter() - t0)
        c_ours.append(time.process_time() - c0)
    cls.step = step
    med = statistics.median
    print(f"10 s at 1 kHz, qdrone-rotors, vehicle {a.vehicle}, medians of {a.repeats}:")
    print(f"  RotorPy loop (mjftc rotorpy): {med(t_rp):.2f} s wall ({med(c_rp):.2f} CPU-s), "
          f"of which Multirotor.step {med(t_step):.2f} s wall")
    print(f"  our engine ({choose_engine(pb_ours, 1)}): {med(t_ours):.2f} s wall "
          f"({med(c_ours):.2f} CPU-s)")


if __name__ == "__main__":
    main()
