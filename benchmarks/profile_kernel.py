"""Where the kernel's time goes: cycles per lane-step in each section of its control step.

    python benchmarks/profile_kernel.py [--law nftsm] [--runs 256] [--general] [--repeats 3]

The generated kernel of the paper scenario (the specialised one by default, as a campaign
runs it; ``--general``: the one single runs use) is copied with a cycle counter read
(``llvm.readcyclecounter``, the TSC) at each ``# ---- `` section comment of the control
step's loop, the differences summed per section into a counter array, and run on one
thread, ``--runs`` runs, ``record_every=10``, with the law ``--law`` (a run-time branch of
the same kernel). The copy is compiled without numba's cache (a minute or two) and never
touches the kernel cache. Not a test.

Attribution is approximate: the counter read is not a barrier, so work still in flight at a
boundary (a few hundred instructions) is counted in the next section; each read costs some
tens of cycles per block step, a few cycles per lane-step, so compare sections, not totals
with the unprofiled kernel. Cycles are the TSC's (its rate is printed), not the core's.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ["NUMBA_NUM_THREADS"] = "1"  # one thread: the counters are not atomic

import argparse  # noqa: E402
import importlib.util  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from llvmlite import ir  # noqa: E402
from numba import types  # noqa: E402
from numba.extending import intrinsic  # noqa: E402


@intrinsic
def tsc(typingctx):
    """The cycle counter (llvm.readcyclecounter: rdtsc on x86)."""
    def codegen(context, builder, sig, args):
        fn = builder.module.declare_intrinsic("llvm.readcyclecounter",
                                              fnty=ir.FunctionType(ir.IntType(64), []))
        return builder.call(fn, [])
    return types.int64(), codegen


@intrinsic
def add_at(typingctx, addr, idx, val):
    """*(int64 *)(addr + 8 idx) += val: the counter array, by its address (the kernel's
    signature is left as it is)."""
    def codegen(context, builder, sig, args):
        a, i, v = args
        p = builder.inttoptr(builder.add(a, builder.mul(i, ir.Constant(ir.IntType(64), 8))),
                             ir.PointerType(ir.IntType(64)))
        builder.store(builder.add(builder.load(p), v), p)
        return context.get_dummy_value()
    return types.void(types.int64, types.int64, types.int64), codegen


def instrument(src: str, addr: int) -> tuple[str, list[str]]:
    """The kernel source with a counter read at each section comment of the step loop."""
    out, names, inloop = [], ["loop head"], False
    probe = ["        _t1 = tsc()", "        add_at(_PROF, {i}, _t1 - _t0)", "        _t0 = _t1"]
    for ln in src.split("\n"):
        if ln.startswith("    for k in range(nsteps + 1):"):
            out += [ln, "        _t0 = tsc()"]
            inloop = True
            continue
        if inloop and ln.strip() and not ln.startswith("        "):
            # the first line after the step loop (the block's fence, or the next def)
            blanks = 0
            while out[-1] == "":
                out.pop()
                blanks += 1
            out += [p.format(i=len(names) - 1) for p in probe] + [""] * blanks
            inloop = False
        elif inloop and ln.startswith("        # ") and (
                ln.startswith("        # ---- ") or "switch exactly at" in ln):
            out += [p.format(i=len(names) - 1) for p in probe]
            names.append(ln.strip().lstrip("# -").split(":")[0][:48])
        out.append(ln)
    text = "\n".join(out).replace("cache=True", "cache=False")
    head = f"from profile_kernel import add_at, tsc\n_PROF = {addr}\n"
    return head + text, names


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--law", default="nftsm")
    ap.add_argument("--runs", type=int, default=256)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--general", action="store_true")
    a = ap.parse_args()
    import numpy as np

    sys.path.insert(0, str(Path(__file__).parent))
    from _host import cpu

    from mjftc.api import prepare, switch_law
    from mjftc.scenario.assemble import build_problem
    from mjftc.sim import engine as E
    from mjftc.sim.kernel import codegen

    sc, pb = prepare("paper")
    if a.law != sc.controller.law:
        sc.controller = switch_law(sc.controller, "controller", a.law)
        pb = build_problem(sc)
    spec = not a.general
    st = E.structure(pb, specialize=spec)[0]
    prof = np.zeros(64, np.int64)
    text, names = instrument(st.source, prof.ctypes.data)
    path = Path(tempfile.mkdtemp(prefix="mjftc-profile-")) / "profiled_kernel.py"
    path.write_text(text)
    ms = importlib.util.spec_from_file_location("profiled_kernel", path)
    mod = importlib.util.module_from_spec(ms)
    sys.modules["profiled_kernel"] = mod
    ms.loader.exec_module(mod)
    codegen._module = lambda _st: mod  # every kernel call of this process runs the copy
    t = time.perf_counter()
    E.simulate_problem(pb, seed=1, runs=a.runs, engine="kernel", record_every=10,
                       specialize=spec)
    print(f"compiled the profiled copy in {time.perf_counter() - t:.0f} s; CPU {cpu()}")
    rows, ths, rates = [], [], []
    for _ in range(a.repeats):
        prof[:] = 0
        c = time.thread_time()
        E.simulate_problem(pb, seed=1, runs=a.runs, engine="kernel", record_every=10,
                           specialize=spec)
        ct = time.thread_time() - c
        ls = a.runs * pb.nsteps
        rows.append(prof[:len(names)] / ls)
        ths.append(ct / ls * 1e9)
        rates.append(prof.sum() / ct / 1e9)
    med = np.median(np.array(rows), axis=0)
    print(f"paper, law {a.law}, {'specialised' if spec else 'general'} kernel, {a.runs} runs, "
          f"one thread; medians of {a.repeats}: thread time "
          f"{statistics.median(ths):.1f} ns per lane-step, counter at "
          f"{statistics.median(rates):.2f} GHz")
    tot = med.sum()
    for nm, v in zip(names, med, strict=True):
        print(f"  {v:7.1f} cycles per lane-step  {100 * v / tot:5.1f} %  {nm}")
    print(f"  {tot:7.1f} in all")


if __name__ == "__main__":
    main()
