"""Reading a result directory for ``mjftc report``: every failure to read a file becomes one
line naming the file, what is wrong and what to do (:class:`~mjftc.errors.UsageError`, exit
code 2), never a traceback."""

from __future__ import annotations

import contextlib
import json
from pathlib import Path

from ..errors import MjftcError, UsageError

__all__ = ["reading", "read_json", "read_text", "read_csv", "read_scenario", "unreadable",
           "resume_fix", "damaged_store"]

RERUN = "rerun the mjftc command that wrote it"


def unreadable(path: Path, why: str, fix: str = RERUN) -> UsageError:
    why = " ".join(str(why).split())[:160] or "cannot be read"
    return UsageError(f"{path}: unreadable ({why}); {fix}")


def resume_fix(command: str | None, default: str) -> str:
    """The hint for a campaign's or sweep's store whose committed data cannot be read: run
    the command that made it again with ``--resume`` (which recomputes what is missing or
    damaged); ``default`` when the store does not record its command."""
    again = (command if "--resume" in command.split() else f"{command} --resume") \
        if command else default
    return f"run the command again with --resume to recompute it: {again}"


def damaged_store(store: Path, labels: list[str], fix: str) -> UsageError:
    """The one line for a store whose ledger lists committed chunks whose files are
    missing or of another size than recorded (``labels``: which)."""
    shown = ", ".join(labels[:5]) + (", ..." if len(labels) > 5 else "")
    return UsageError(f"{store}: {len(labels)} committed chunk(s) have missing or damaged "
                      f"files ({shown}); {fix}")


@contextlib.contextmanager
def reading(path: Path, fix: str | None = None):
    """Turn any failure while reading ``path`` into one line naming it (and ``fix``, what
    to do, if given)."""
    try:
        yield
    except FileNotFoundError:
        raise UsageError(f"{path}: missing; " + (fix or "rerun the mjftc command that wrote "
                         f"{Path(path).parent}")) from None
    except MjftcError as exc:
        raise unreadable(path, exc, fix or RERUN) from None
    except Exception as exc:  # noqa: BLE001 - a file of any content must give one line
        raise unreadable(path, f"{type(exc).__name__}: {exc}", fix or RERUN) from None


def read_text(path: Path) -> str:
    with reading(path):
        return Path(path).read_text(encoding="utf-8")


def read_json(path: Path):
    with reading(path):
        return json.loads(Path(path).read_text(encoding="utf-8"))


def read_csv(path: Path):
    """(columns, 2-D float array) of a CSV file with a header row (trajectory.csv)."""
    import numpy as np

    with reading(path):
        with open(path, encoding="utf-8") as fh:
            cols = fh.readline().strip().split(",")
            if len(cols) < 2:
                raise ValueError("no header row")
            tab = np.loadtxt(fh, delimiter=",", ndmin=2)
        if tab.shape[1] != len(cols):
            raise ValueError(f"{tab.shape[1]} values per row for {len(cols)} columns")
        return cols, tab


def read_scenario(path: Path):
    """The scenario of ``path`` (a scenario.toml mjftc wrote)."""
    from ..scenario.schema import load_scenario_file

    with reading(path):
        return load_scenario_file(path)
