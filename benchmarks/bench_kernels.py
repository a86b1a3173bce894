"""The general kernel (values are data: no compile on a value edit) against the kernel
specialised on the entry kinds (zeros left out, constants hoisted), side by side.

    python benchmarks/bench_kernels.py [--runs 1024] [--repeats 7]
    python benchmarks/bench_kernels.py --against OTHER/src [--rounds 5] [--repeats 3]

Paper scenario, ``simulate_problem(engine="kernel", record_every=10)`` in one process, the two
kernels interleaved call by call; medians of wall and CPU (process_time: both cores' threads)
seconds, and trajectory-steps/s. Both kernels must be compiled (the first call of each
compiles it if not: about a minute). Not a test.

``--against``: this tree's kernels and another checkout's side by side. When the modules the
kernel files import (lanes.py, draws.py, args.py, model/signals.py) are the same bytes in
both trees, in one process, call by call: the other tree writes its kernel files for the
paper into the kernel cache and names them, and this process runs them on the same
arguments by their key (this host's speed moves 30-50 % between minutes and even within
one: only calls a second apart compare). Otherwise one process per tree and round,
alternated. The summary gives each tree's medians and the median of the paired ratios of
CPU time (this tree / the other).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

HERE = Path(__file__).resolve()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=1024)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--against", metavar="OTHER/src", default=None)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--json", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.against:
        return against(a)
    from mjftc.api import prepare
    from mjftc.sim import engine
    from mjftc.sim.engine import simulate_problem

    _, pb = prepare("paper")
    res: dict = {"general": [], "specialised": []}
    for nm in res:
        simulate_problem(pb, seed=1, runs=a.runs, engine="kernel", record_every=10,
                         specialize=nm == "specialised")
    inner = _time_compiled_call(engine)
    for _ in range(a.repeats):
        for nm in res:
            c, w = time.process_time(), time.perf_counter()
            simulate_problem(pb, seed=1, runs=a.runs, engine="kernel", record_every=10,
                             specialize=nm == "specialised")
            res[nm].append((time.process_time() - c, time.perf_counter() - w, inner.pop()))
    if a.json:
        print(json.dumps({nm: [statistics.median(x for x, _, _ in v),
                               statistics.median(y for _, y, _ in v)] for nm, v in res.items()}))
        return
    print(f"load average {os.getloadavg()[0]:.1f}; paper, {a.runs} runs, record_every=10")
    for nm, v in res.items():
        cpu = sorted(x for x, _, _ in v)[len(v) // 2]
        wall = sorted(y for _, y, _ in v)[len(v) // 2]
        call = sorted(z for _, _, z in v)[len(v) // 2]
        print(f"  {nm:12s} wall {wall:.3f} s  cpu {cpu:.3f} s  "
              f"{a.runs * pb.nsteps / wall:.3g} trajectory-steps/s; of the wall the "
              f"compiled call {call:.3f} s ({a.runs * pb.nsteps / call:.3g} steps/s), "
              f"before it (draws and arguments, one core) {wall - call:.3f} s")


def _time_compiled_call(engine) -> list:
    """Wrap ``engine.kernel_for`` and ``engine.run_segments`` so that each kernel call
    appends its wall time to the returned list. simulate_problem spends the rest before
    it: the first runs' draws on one core (all of them for a batch drawn first), the
    arguments; in a pipelined batch (sim/kernel/pipeline.py) the later draws run inside
    the call, beside the blocks."""
    got: list = []

    def timed(fn):
        def call(*args):
            w = time.perf_counter()
            out = fn(*args)
            got.append(time.perf_counter() - w)
            return out

        return call

    own = engine.kernel_for
    engine.kernel_for = lambda st: timed(own(st))
    engine.run_segments = timed(engine.run_segments)
    return got


HELPERS = ("mjftc/sim/kernel/lanes.py", "mjftc/sim/kernel/draws.py", "mjftc/sim/kernel/args.py",
           "mjftc/model/signals.py")
WRITE_KEYS = """
import json
from mjftc.api import prepare
from mjftc.sim.engine import structure
from mjftc.sim.kernel import codegen as C
_, pb = prepare("paper")
keys = {}
for sp in (True, False):
    st = structure(pb, specialize=sp)[0]
    if not C._path(st).exists():
        C._write(C._path(st), st.source)
    keys["specialised" if sp else "general"] = st.key
print(json.dumps(keys))
"""


def against(a) -> None:
    """This tree's kernels against ``a.against``'s (module docstring)."""
    trees = {"this": HERE.parents[1] / "src", "other": Path(a.against).resolve()}
    same = all((trees["this"] / h).read_bytes() == (trees["other"] / h).read_bytes()
               for h in HELPERS)
    got = _in_process(a, trees["other"]) if same else _processes(a, trees)
    n = a.runs * _nsteps()
    how = "in one process, call by call" if same else "one process per tree and round"
    print(f"load average {os.getloadavg()[0]:.1f}; paper, {a.runs} runs, record_every=10; "
          f"{how}; this = {trees['this']}, other = {trees['other']}")
    for nm in ("general", "specialised"):
        for t in trees:
            cpu = statistics.median(r[nm][0] for r in got[t])
            wall = statistics.median(r[nm][1] for r in got[t])
            print(f"  {nm:12s} {t:5s} wall {wall:.3f} s  cpu {cpu:.3f} s  "
                  f"{n / wall:.3g} trajectory-steps/s")
        ratios = sorted(x[nm][0] / y[nm][0] for x, y in zip(got["this"], got["other"],
                                                           strict=True))
        print(f"  {nm:12s} CPU this / other, paired: median {statistics.median(ratios):.3f} "
              f"({ratios[0]:.3f}-{ratios[-1]:.3f}, {len(ratios)} pairs)")


def _in_process(a, other: Path) -> dict:
    from mjftc.api import prepare
    from mjftc.sim.engine import simulate_problem
    from mjftc.sim.kernel import codegen as C

    out = subprocess.run([sys.executable, "-c", WRITE_KEYS], check=True, text=True,
                         capture_output=True, env=dict(os.environ, PYTHONPATH=str(other)))
    keys = json.loads(out.stdout.strip().splitlines()[-1])
    own = C.Structure.key.fget
    use: dict = {}
    C.Structure.key = property(lambda st: use.get(st.specialized, own(st)))
    _, pb = prepare("paper")

    def call(tree, nm):
        use.clear()
        if tree == "other":
            use[nm == "specialised"] = keys[nm]
        c, w = time.process_time(), time.perf_counter()
        simulate_problem(pb, seed=1, runs=a.runs, engine="kernel", record_every=10,
                         specialize=nm == "specialised")
        return time.process_time() - c, time.perf_counter() - w

    for tree in ("this", "other"):  # compiled on first use
        for nm in ("general", "specialised"):
            call(tree, nm)
    got: dict = {"this": [], "other": []}
    for _ in range(a.rounds * a.repeats):
        for tree in got:
            got[tree].append({nm: call(tree, nm) for nm in ("general", "specialised")})
    C.Structure.key = property(own)
    return got


def _processes(a, trees) -> dict:
    got: dict = {t: [] for t in trees}
    for _ in range(a.rounds):
        for t, src in trees.items():
            env = dict(os.environ, PYTHONPATH=str(src))
            out = subprocess.run([sys.executable, str(HERE), "--json", "--runs", str(a.runs),
                                  "--repeats", str(a.repeats)], env=env, check=True,
                                 capture_output=True, text=True).stdout
            got[t].append(json.loads(out.strip().splitlines()[-1]))
    return got


def _nsteps() -> int:
    from mjftc.api import prepare

    return prepare("paper")[1].nsteps


if __name__ == "__main__":
    main()
