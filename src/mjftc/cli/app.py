"""Command line: parse, call the library, print, exit codes. One module per command
(:mod:`.scenarios` holds ``scenarios`` and ``show``); :mod:`.common` what they share.

Exit codes: 0 success; 1 the method could not deliver (design infeasible, not certified,
simulation diverged); 2 bad input (one line on stderr naming the field, the value and the
fix; nothing written).
"""

from __future__ import annotations

import os
import sys

import typer

from . import (
    compare,
    design,
    montecarlo,
    report,
    reproduce,
    robustness,
    rotorpy,
    scenarios,
    simulate,
    sweep,
)
from .provenance import record_commands, version_option

__all__ = ["app", "main", "run"]

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="Observer-based fault-tolerant control of Markov jump nonlinear systems.")

# in the order of `mjftc --help`
for _command in (scenarios, simulate, reproduce, design, compare, montecarlo, sweep, report,
                 rotorpy, robustness):
    _command.register(app)
record_commands(app)  # every result written records the command line (mjftc.provenance)
version_option(app)


def _click_errors() -> tuple[tuple, tuple]:
    """Click's UsageError and Abort classes: typer >= 0.16 carries its own copy of click
    (``typer._click``), older ones use click itself; both where both exist."""
    usage, abort = [], []
    for name in ("typer._click.exceptions", "click.exceptions"):
        try:
            mod = __import__(name, fromlist=["UsageError"])
        except ImportError:
            continue
        usage.append(mod.UsageError)
        if hasattr(mod, "Abort"):
            abort.append(mod.Abort)
    return tuple(usage), tuple(abort)


def run(args: list[str] | None = None) -> int:
    """Run the command line ``args`` (default ``sys.argv[1:]``) in this process and return
    its exit code, with usage errors as one line on stderr (what :func:`main` runs; tests
    call it to see the exit code and the stderr of the console script without a process)."""
    usage, abort = _click_errors()
    try:
        # not standalone: click's usage errors come back as exceptions, printed here as our
        # one line instead of typer's usage box (a missing --out, a bad option value, an
        # unknown option or command)
        ret = app(args=args, prog_name="mjftc", standalone_mode=False)
        code = ret if isinstance(ret, int) and not isinstance(ret, bool) else 0
    except usage as exc:
        if type(exc).__name__ == "NoArgsIsHelpError":  # `mjftc` alone: the help, as before
            typer.echo(exc.ctx.get_help())
            return 2
        cmd = exc.ctx.command_path if exc.ctx is not None else "mjftc"
        typer.echo(f"error: {exc.format_message()} (see '{cmd} --help')", err=True)
        code = 2
    except abort:
        typer.echo("interrupted", err=True)
        code = 130
    except SystemExit as exc:
        if exc.code is None or isinstance(exc.code, int):
            code = exc.code or 0
        else:  # a message: let Python print it as it would
            raise
    return code


def main():
    """The console script. Ends with ``os._exit`` once the command has returned and the
    standard streams are flushed: every file of ours is closed and renamed into place by
    then, and the interpreter's own shutdown (finalising numba, llvmlite, matplotlib, zarr
    and their threads) took 0.4 s of a 10^4-run campaign's 9 s (measured)."""
    code = run()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
