"""Every script in examples/ runs headless, as a user would run it."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = sorted((Path(__file__).parent.parent / "examples").glob("*.py"))


@pytest.mark.parametrize("script", EXAMPLES, ids=[p.name for p in EXAMPLES])
def test_example_runs(script, tmp_path):
    r = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True,
                       text=True, timeout=300, env={**os.environ, "MPLBACKEND": "Agg"})
    assert r.returncode == 0, r.stderr
    m = re.search(r"difference from mjftc\.simulate: ([0-9.e+-]+)", r.stdout)
    if m:  # the examples that check themselves against the engine say by how much
        assert float(m.group(1)) < 1e-8, r.stdout


def test_there_are_examples():
    assert any(p.name == "flight_loop.py" for p in EXAMPLES)
