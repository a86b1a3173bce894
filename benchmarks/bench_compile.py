"""How long a kernel structure takes to compile from an empty cache, this checkout side by
side with another (its ``src`` directory). Not a test.

    python benchmarks/bench_compile.py [--against OTHER/src] [--cases paper,rotors]

Each compile is a fresh subprocess with an empty kernel cache (``MJFTC_KERNEL_CACHE``, a
new temporary directory) and no background compile, that simulates 0.1 s of the case on
the kernel: the time is numba's compile of that structure (and a few ms of the run). With
``--against``, the other tree's compile of the same case runs at the same time, one per
core, so the host's state is the same for both; the report is the CPU seconds of each and
their ratio, and the compiled block's largest numba passes (``pipeline_times``).

Cases: ``paper`` (the general kernel of the paper's 6-state system), ``paper-spec`` (the
kernel specialised on its entry kinds, what a campaign runs), ``matrices`` (a 4-state
two-axis matrices plant, the suite's second structure), ``rotors`` (the rotor vehicle's own
template, scenario ``qdrone-rotors``).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from _host import cpu

HERE = Path(__file__).resolve().parent
SRC = HERE.parent / "src"

CHILD = r"""
import json, os, sys, time
case = sys.argv[1]
import mjftc
from mjftc.sim.kernel import codegen
c0 = time.process_time()
if case == "matrices":
    sys.path.insert(0, sys.argv[2])
    from conftest import matrices_scenario
    mjftc.simulate(matrices_scenario(), horizon=0.1, engine="kernel")
else:
    name = {"paper": "paper", "paper-spec": "paper", "rotors": "qdrone-rotors"}[case]
    mjftc.simulate(name, horizon=0.1, engine="kernel")
cpu = time.process_time() - c0
passes, overloads = {}, {}
for key in codegen._LOADED:
    mod = sys.modules[f"mjftc_kernel_{key}"]
    for sig in mod._block.signatures:
        for pl in mod._block.get_metadata(sig).get("pipeline_times", {}).values():
            for p, v in pl.items():
                nm = p.split("_", 1)[-1]
                passes[nm] = passes.get(nm, 0.0) + v.run
    for fn in ("_block", "run_kernel"):  # run_kernel: compiled in the older trees only
        n = len(getattr(getattr(mod, fn, None), "signatures", ()))
        if n:
            overloads[fn] = n
print(json.dumps({"cpu": cpu, "passes": passes, "overloads": overloads}))
"""


def _start(src: Path, case: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(src), MJFTC_KERNEL_CACHE=tempfile.mkdtemp(),
               MJFTC_BACKGROUND_COMPILE="0", OPENBLAS_NUM_THREADS="1",
               MJFTC_KERNEL_SPECIALIZE="1" if case == "paper-spec" else "0")
    return subprocess.Popen([sys.executable, "-c", CHILD, case, str(HERE.parent / "tests")],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                            text=True)


def _result(p: subprocess.Popen) -> dict:
    out, _ = p.communicate()
    if p.returncode != 0:
        raise SystemExit(f"a compile failed (exit {p.returncode})")
    return json.loads(out.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--against", type=Path, default=None,
                    help="another checkout's src directory, compiled side by side")
    ap.add_argument("--cases", default="paper,paper-spec,rotors")
    a = ap.parse_args()
    print(f"{cpu()}; this tree {SRC}" + (f", against {a.against}" if a.against else ""))
    for case in a.cases.split(","):
        mine = _start(SRC, case)
        other = _start(a.against, case) if a.against else None
        r = _result(mine)
        top = sorted(((v, k) for k, v in r["passes"].items()), reverse=True)[:5]
        line = f"{case:11s} this {r['cpu']:6.1f} CPU-s"
        if other is not None:
            o = _result(other)
            line += f"   other {o['cpu']:6.1f} CPU-s   ratio {r['cpu'] / o['cpu']:.2f}"
        print(line)
        print("            the block's passes (s, all its overloads): "
              + ", ".join(f"{k} {v:.1f}" for v, k in top) + f"; overloads {r['overloads']}")


if __name__ == "__main__":
    main()
