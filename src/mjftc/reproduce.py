"""``mjftc reproduce``: the paper's Section 4 in one command.

Runs the packaged ``paper`` scenario into ``DIR/paper`` (trajectory, metrics, Figs. 5-8),
then the comparisons of :mod:`mjftc.compare`: Figs. 5-10 in ``DIR/figures``,
``comparison.csv``/``comparison.md`` and ``summary.md`` (which claims of Section 4 hold).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

from .api import prepare
from .errors import SimulationDiverged
from .io import staged_dir
from .report import write_run_files
from .sim.engine import simulate_problem


def reproduce(out: Path, seed: int | None = None) -> Iterator[str]:
    """Write the reproduction into ``out``; yields progress lines."""
    out = Path(out)
    sc, pb = prepare("paper", seed=seed)
    with staged_dir(out) as tmp:
        res = simulate_problem(pb, seed=sc.simulation.seed)
        m = write_run_files(res, tmp / "paper")
        if res.diverged[0]:
            raise SimulationDiverged(res.divergence_message(0))
        ang = {k: v["settling_time"] for k, v in list(m["states"].items())[:3]}
        fe = m["fault_estimation_error"]
        yield (f"paper run (seed {sc.simulation.seed}): settling times {ang} s, "
               f"RMS |g - ghat| over the last 70%: {fe['rms_last70']:.4g} N m")
        try:
            from .compare import reproduce_comparisons
        except ModuleNotFoundError as exc:
            if exc.name != "mjftc.compare":
                raise
        else:
            yield from reproduce_comparisons(tmp, sc, res)
    yield f"wrote {out}"
