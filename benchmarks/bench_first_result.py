"""Issue 16: the first result in seconds, and no compile when only values change.

    python benchmarks/bench_first_result.py [--repeats 3] [--skip-empty]

Each measurement is a fresh ``mjftc`` subprocess (wall time, start-up included), side by
side with the same command forced onto the compiled kernel (``MJFTC_ENGINE=kernel``, the
behaviour before issue 16: a new structure compiles first).

1. Value edits. Warm cache (the paper's general kernel compiled). Each edit changes only
   values, but so that matrix entries turn zero, equal in every mode, or mode-dependent:
   the specialised kernel of the old design (MJFTC_KERNEL_SPECIALIZE=1) would be a new
   structure for each (its key is printed: "new" means a compile of about a minute); the
   general kernel has one key for all. Wall time of ``mjftc simulate`` for each.
2. A new structure from an empty kernel cache and an empty design cache (a fresh
   install): ``mjftc simulate`` of a 4-state matrices scenario and of ``paper``, and
   ``mjftc reproduce --no-rotorpy`` (what the README's install, without the RotorPy extra,
   runs); ``auto`` (the default: the numpy reference loop serves the runs while the kernel
   compiles in the background) against ``kernel`` (compile first). For ``reproduce`` also
   the time its paper's Section 4 is written (the line saying so: the issue's "at most
   30 s"). The benchmark waits for each background compile to end before the next
   measurement. ``--reproduce N`` runs only the ``reproduce`` case, N times, ``auto``
   only, alternated with ``--against OTHER/src`` (another tree on PYTHONPATH) if given.
3. Concurrency: two campaigns started at once on an empty cache (both must succeed with
   the same statistics); a campaign started right after a first ``simulate`` (it waits for
   that command's background compile).

Medians of ``--repeats`` (the empty-cache part once per engine: each costs a compile).
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BIN = Path(sys.executable).parent / "mjftc"
ROOT = Path(__file__).resolve().parents[1]

SMALL = """
name = "small4"
[plant]
kind = "matrices"
states = ["a", "b", "va", "vb"]
units = ["rad", "rad", "rad/s", "rad/s"]
A = [[[0, 0, 1, 0], [0, 0, 0, 1], [-4, 0, -0.4, 0], [0, -9, 0, -0.6]],
     [[0, 0, 1, 0], [0, 0, 0, 1], [-1, 0.5, -0.2, 0], [0, -2, 0, -0.1]]]
B = [[[0, 0], [0, 0], [2, 0], [0, 3]], [[0, 0], [0, 0], [1, 0], [0.5, 1.5]]]
C = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]
F = [[0, 0], [0, 0], [1, 0], [0, 1]]
[markov]
generator = [[-2.0, 2.0], [3.0, -3.0]]
initial_mode = 1
[initial]
x = [0.3, -0.2, 0.1, 0.0]
[controller]
law = "pd"
kp = 9.0
kd = 6.0
[simulation]
horizon = 10.0
control_rate = 1000.0
"""


def _paper_text() -> str:
    return (ROOT / "src" / "mjftc" / "scenarios" / "paper.toml").read_text()


def _edits() -> dict[str, str]:
    """Value edits of the paper scenario (text replacements; checked to apply)."""
    import tomllib

    base = _paper_text()
    doc = tomllib.loads(base)
    out = {}
    pl = doc["plant"]
    eff = pl.get("effectiveness")
    if eff is not None:
        # the example: only roll fails (modes 3 and 4 = (1,1,1) and (0.5,1,1))
        e2 = [list(r) for r in eff]
        e2[2], e2[3] = [1.0, 1.0, 1.0], [0.5, 1.0, 1.0]
        out["only roll fails (entries equal across modes)"] = _set(base, "effectiveness", e2)
        e3 = [[1.0, 1.0, 1.0] for _ in eff]
        out["no fault in any mode (B equal in every mode)"] = _set(base, "effectiveness", e3)
    out["zeta = 0 (values only)"] = _replace_key(base, "observer", "zeta", "0.0")
    return out


def _set(text: str, key: str, value) -> str:
    import re

    pat = re.compile(rf"^{key}\s*=\s*\[.*?\]\]\s*$", re.S | re.M)
    new, k = pat.subn(f"{key} = {value!r}", text, count=1)
    assert k == 1, key
    return new


def _replace_key(text: str, section: str, key: str, value: str) -> str:
    lines = text.splitlines()
    sec = None
    for i, ln in enumerate(lines):
        s = ln.strip()
        if s.startswith("["):
            sec = s.strip("[]")
        elif sec == section and s.split("=")[0].strip() == key:
            lines[i] = f"{key} = {value}"
            return "\n".join(lines) + "\n"
    # absent: add it to the section
    for i, ln in enumerate(lines):
        if ln.strip() == f"[{section}]":
            lines.insert(i + 1, f"{key} = {value}")
            return "\n".join(lines) + "\n"
    raise AssertionError(section)


def _run(args: list[str], env: dict) -> float:
    t0 = time.perf_counter()
    p = subprocess.run([str(BIN), *args], env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        raise SystemExit(f"{args}: exit {p.returncode}\n{p.stderr}")
    return wall


def _run_until(args: list[str], env: dict, marker: str) -> tuple[float, float]:
    """Wall time until a line of the command's output contains ``marker``, and in all."""
    t0 = time.perf_counter()
    p = subprocess.Popen([str(BIN), *args], env=env, stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, text=True)
    at = float("nan")  # the marker never printed
    lines = []
    for line in p.stdout:
        lines.append(line)
        if marker in line and math.isnan(at):
            at = time.perf_counter() - t0
    code = p.wait()
    wall = time.perf_counter() - t0
    if code != 0:
        raise SystemExit(f"{args}: exit {code}\n{''.join(lines[-20:])}")
    return at, wall


SECTION4 = "(the paper's Section 4)"


def _wait_background(cache: Path, limit: float = 900.0) -> float:
    t0 = time.perf_counter()
    while any(cache.glob(".compiling-*")) and time.perf_counter() - t0 < limit:
        time.sleep(0.5)
    return time.perf_counter() - t0


def _keys(path: Path) -> tuple[str, str]:
    code = ("import sys; from mjftc.api import prepare; from mjftc.sim.engine import "
            "structure; pb = prepare(sys.argv[1])[1]; "
            "print(structure(pb, specialize=False)[0].key, "
            "structure(pb, specialize=True)[0].key)")
    out = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True,
                         text=True, check=True).stdout.split()
    return out[0], out[1]


def value_edits(repeats: int) -> None:
    tmp = Path(tempfile.mkdtemp(prefix="mjftc-bench-edit-"))
    env = dict(os.environ, MJFTC_ENGINE="auto")
    base = tmp / "paper.toml"
    base.write_text(_paper_text())
    _run(["simulate", str(base), "--out", str(tmp / "warm")], dict(env, MJFTC_ENGINE="kernel"))
    g0, s0 = _keys(base)
    print("\n1. value edits, warm cache (wall of `mjftc simulate`, median of "
          f"{repeats}; key: general / specialised)")
    rows = [("paper as packaged", base)]
    for name, text in _edits().items():
        p = tmp / f"edit{len(rows)}.toml"
        p.write_text(text)
        rows.append((name, p))
    for name, p in rows:
        g, s = _keys(p)
        walls = sorted(_run(["simulate", str(p), "--out", str(tmp / f"o{i}{p.stem}")], env)
                       for i in range(repeats))
        print(f"   {name:48s} {walls[len(walls) // 2]:6.2f} s   general key "
              f"{'same' if g == g0 else 'NEW'}, specialised key "
              f"{'same' if s == s0 else 'new (a compile)'}")


def empty_cache() -> None:
    print("\n2. from an empty kernel cache and an empty design cache (one run each)")
    tmp = Path(tempfile.mkdtemp(prefix="mjftc-bench-empty-"))
    small = tmp / "small4.toml"
    small.write_text(SMALL)
    cases = [("simulate 4-state matrices", ["simulate", str(small)]),
             ("simulate paper", ["simulate", "paper"]),
             ("reproduce", ["reproduce", "--no-rotorpy"])]
    for name, args in cases:
        for engine in ("auto", "kernel"):
            kc = Path(tempfile.mkdtemp(prefix="kc-", dir=tmp))
            dc = Path(tempfile.mkdtemp(prefix="dc-", dir=tmp))
            env = dict(os.environ, MJFTC_ENGINE=engine, MJFTC_KERNEL_CACHE=str(kc),
                       MJFTC_CACHE=str(dc))
            out = tmp / f"out-{engine}-{len(list(tmp.iterdir()))}"
            if args[0] == "reproduce":
                at, wall = _run_until([*args, "--out", str(out)], env, SECTION4)
                sec4 = f", Section 4 written at {at:.1f} s"
            else:
                wall, sec4 = _run([*args, "--out", str(out)], env), ""
            bgw = _wait_background(kc)
            extra = (f" (then the background compile ran {bgw:.0f} s more)"
                     if engine == "auto" else "")
            print(f"   {name:28s} {engine:6s} {wall:6.1f} s{sec4}{extra}")


def reproduce_rounds(rounds: int, against: str | None) -> None:
    """``mjftc reproduce --no-rotorpy`` from empty caches, ``rounds`` times, alternated with
    the tree ``against`` (its ``src`` on PYTHONPATH): when Section 4 is written, and the
    whole run. Each round waits for the background compiles it started."""
    print(f"\n2'. reproduce --no-rotorpy from empty caches, {rounds} round(s), alternated")
    tmp = Path(tempfile.mkdtemp(prefix="mjftc-bench-rep-"))
    trees = [("this tree", str(ROOT / "src"))] + ([("against", against)] if against else [])
    res: dict[str, list] = {name: [] for name, _ in trees}
    for r in range(rounds):
        for name, src in trees:
            kc = Path(tempfile.mkdtemp(prefix="kc-", dir=tmp))
            dc = Path(tempfile.mkdtemp(prefix="dc-", dir=tmp))
            env = dict(os.environ, MJFTC_ENGINE="auto", MJFTC_KERNEL_CACHE=str(kc),
                       MJFTC_CACHE=str(dc), PYTHONPATH=src)
            at, wall = _run_until(["reproduce", "--no-rotorpy", "--out",
                                   str(tmp / f"out-{r}-{len(res[name])}-{name[0]}")],
                                  env, SECTION4)
            _wait_background(kc)
            res[name].append((at, wall))
            print(f"   round {r + 1} {name:9s} ({src}): Section 4 at {at:5.1f} s, "
                  f"all at {wall:5.1f} s", flush=True)
    for name, v in res.items():
        print(f"   {name:9s} median: Section 4 at {statistics.median(x for x, _ in v):.1f} s, "
              f"all at {statistics.median(y for _, y in v):.1f} s")


def concurrency() -> None:
    """Two campaigns at once on an empty cache; and a campaign started while the background
    compile of a first ``simulate`` runs (it waits for it instead of compiling beside it)."""
    import json

    print("\n3. concurrency on an empty kernel cache (the design cache warm)")
    tmp = Path(tempfile.mkdtemp(prefix="mjftc-bench-conc-"))
    kc = tmp / "kc"
    env = dict(os.environ, MJFTC_KERNEL_CACHE=str(kc))
    t0 = time.perf_counter()
    ps = [subprocess.Popen([str(BIN), "montecarlo", "paper", "--runs", "64", "--out",
                            str(tmp / f"mc{i}")], env=env, stdout=subprocess.DEVNULL,
                           stderr=subprocess.PIPE, text=True) for i in range(2)]
    codes = [p.wait() for p in ps]
    wall = time.perf_counter() - t0
    same = (json.loads((tmp / "mc0" / "summary.json").read_text())["metrics"]
            == json.loads((tmp / "mc1" / "summary.json").read_text())["metrics"]
            if codes == [0, 0] else False)
    print(f"   two montecarlo at once: exit codes {codes}, identical statistics {same}, "
          f"{wall:.0f} s, {len(list(kc.glob('__pycache__/*.nbi')))} kernel index file(s)")
    kc2 = tmp / "kc2"
    env2 = dict(os.environ, MJFTC_KERNEL_CACHE=str(kc2), MJFTC_ENGINE="auto")
    t0 = time.perf_counter()
    _run(["simulate", "paper", "--out", str(tmp / "s")], env2)
    t1 = time.perf_counter()
    _run(["montecarlo", "paper", "--runs", "64", "--out", str(tmp / "mc2")], env2)
    t2 = time.perf_counter()
    print(f"   simulate (served, {t1 - t0:.1f} s) then montecarlo at once: the campaign "
          f"took {t2 - t1:.0f} s (it waited for the background compile)")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--skip-empty", action="store_true")
    ap.add_argument("--skip-concurrency", action="store_true")
    ap.add_argument("--reproduce", type=int, default=0, metavar="N",
                    help="only the reproduce case, N rounds")
    ap.add_argument("--against", default=None, metavar="OTHER/src",
                    help="with --reproduce: alternate with this tree")
    a = ap.parse_args()
    import platform

    cpu = next((ln.split(":", 1)[1].strip() for ln in open("/proc/cpuinfo")
                if ln.startswith("model name")), platform.processor())
    print(f"CPU: {cpu}, {os.cpu_count()} cores; load average {os.getloadavg()[0]:.1f}")
    if a.reproduce:
        reproduce_rounds(a.reproduce, a.against)
        return
    value_edits(a.repeats)
    if not a.skip_empty:
        empty_cache()
    if not a.skip_concurrency:
        concurrency()


if __name__ == "__main__":
    main()
