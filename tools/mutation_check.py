"""Plant known bugs one at a time and check that the suite catches each (a mutation check).

    python tools/mutation_check.py [--only NAME]

Each mutant is one textual change to one source file, applied to a copy of ``src/`` and
``tests/`` in a temporary directory (the checkout is never touched), followed by the tests
that should catch it (``PYTHONPATH`` puts the copy first). A mutant is KILLED when those
tests fail, SURVIVED when they pass. Exit code 1 if any survived. The kernel is keyed by its
generated source, so a mutant of the kernel's code compiles a kernel of its own (about a
minute); run it by hand, not in CI.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

#: name, file, text, replacement, tests that must catch it (the issue-17 table and since)
MUTANTS = [
    ("fafe-gain-sign", "src/mjftc/estimation/adaptive.py",
     "        Lp = L[i] + zeta * F[i] @ K[i]\n", "        Lp = L[i] - zeta * F[i] @ K[i]\n",
     ["tests/test_observer.py"]),
    ("setpoint-sign", "src/mjftc/sim/kernel/sections.py",
     'e(f"z1_{a} = xh_{a} - xd_{a}", 1)', 'e(f"z1_{a} = xh_{a} + xd_{a}", 1)',
     ["tests/test_flight.py::test_nonzero_set_point_every_law"]),
    ("holding-times-10-percent", "src/mjftc/model/markov.py",
     "t += rng.exponential(1.0 / q[i])", "t += 1.1 * rng.exponential(1.0 / q[i])",
     ["tests/test_markov.py"]),
    ("ci-half-width-doubled", "src/mjftc/campaign/summary.py",
     'half = Z95 * std / np.sqrt(tp["cnt"])', 'half = 2 * Z95 * std / np.sqrt(tp["cnt"])',
     ["tests/test_campaign.py::test_error_moment_statistics_recomputed_from_the_runs"]),
    ("breaks-ignored", "src/mjftc/sim/reference.py",
     "return [t0, *sorted(set(inner)), t1]",
     "return [t0, *sorted(set(s for s in inner if s in path.times)), t1]",
     ["tests/test_flight.py::test_kernel_equals_numpy_reference_loop"]),
]


def run(name, rel, old, new, tests) -> bool:
    """True if the mutant is killed."""
    with tempfile.TemporaryDirectory(prefix=f"mutant-{name}-") as d:
        d = Path(d)
        for part in ("src", "tests", "examples"):
            shutil.copytree(ROOT / part, d / part)
        shutil.copy(ROOT / "pyproject.toml", d / "pyproject.toml")
        f = d / rel
        text = f.read_text()
        if text.count(old) != 1:
            raise SystemExit(f"{name}: the text to mutate is not found once in {rel}")
        f.write_text(text.replace(old, new))
        env = {**os.environ, "PYTHONPATH": str(d / "src")}
        r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider",
                            *tests], cwd=d, env=env, capture_output=True, text=True)
        return r.returncode != 0


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--only")
    a = ap.parse_args()
    # the unmutated copy must pass the same tests, or a "kill" would say nothing
    for name, rel, old, _, tests in MUTANTS:
        if (not a.only or name == a.only) and run(f"{name}-baseline", rel, old, old, tests):
            raise SystemExit(f"{name}: its tests fail without the mutant; fix that first")
    survived = 0
    for name, rel, old, new, tests in MUTANTS:
        if a.only and name != a.only:
            continue
        killed = run(name, rel, old, new, tests)
        survived += not killed
        print(f"{name}: {'KILLED' if killed else 'SURVIVED'} ({', '.join(tests)})", flush=True)
    return 1 if survived else 0


if __name__ == "__main__":
    sys.exit(main())
