"""What every command shares: one line and an exit code for every error, the library's
parameter names worded as the command's flags, the scenario argument, the compile notice."""

from __future__ import annotations

import contextlib
import functools
import re
from pathlib import Path
from typing import Annotated

import typer

from ..errors import MjftcError, UsageError

__all__ = ["fail", "guarded", "flag_terms", "to_flags", "Scenario_", "compile_notice",
           "check_out"]

Scenario_ = Annotated[str, typer.Argument(help="TOML path or packaged scenario name")]
# the campaign options `montecarlo` and `sweep` share
Seed_ = Annotated[int | None, typer.Option(help="overrides simulation.seed")]
Chunk_ = Annotated[int, typer.Option(help="runs per chunk (commit unit)")]
Workers_ = Annotated[int, typer.Option(
    help="local workers: 1 runs in this process, W > 1 in W processes")]
Scheduler_ = Annotated[str | None, typer.Option(
    help="Dask scheduler address, e.g. tcp://127.0.0.1:8786")]
ForceWorkers_ = Annotated[bool, typer.Option(
    "--force-workers", help="allow more --workers than cores")]


def fail(exc: MjftcError):
    typer.echo(f"error: {exc}", err=True)
    raise typer.Exit(exc.exit_code)


def guarded(fn):
    """Turn mjftc errors into one line on stderr and their exit code; no traceback."""

    @functools.wraps(fn)
    def wrapper(*a, **kw):
        try:
            return fn(*a, **kw)
        except MjftcError as exc:
            fail(exc)
        except OSError as exc:
            # the output location: a read-only file system, no permission, disk full where
            # the library has no more to say (a campaign's chunks: StorageError)
            where = f": {exc.filename}" if exc.filename else ""
            typer.echo(f"error: cannot write{where} ({exc.strerror or exc}); choose an --out "
                       "on a writable file system with free space", err=True)
            raise typer.Exit(2) from None
        except KeyboardInterrupt:
            typer.echo("interrupted", err=True)
            raise typer.Exit(130) from None

    return wrapper


def to_flags(message: str, params) -> str:
    """``message`` with the library's parameter names worded as flags: ``runs=0`` becomes
    ``--runs 0``, ``resume=True`` ``--resume``, ``observers:`` ``--observers:``, a quoted
    ```margin``` ``--margin`` (only the names in ``params``, the command's options of the
    same name)."""
    names = "|".join(re.escape(p) for p in params)
    pat = re.compile(rf"(?<![\w-])({names})(=True\b|=|:)|`({names})`")

    def flag(m):
        if m[3] is not None:
            return "--" + m[3].replace("_", "-")
        f = "--" + m[1].replace("_", "-")
        return {"=True": f, "=": f + " ", ":": f + ":"}[m[2]]

    return pat.sub(flag, message)


@contextlib.contextmanager
def flag_terms(*params: str, errors: tuple[type[MjftcError], ...] = (UsageError,)):
    """Re-word an error of the library raised inside the block (a :class:`UsageError`, or
    any of ``errors``) in this command's flags (:func:`to_flags`); the library names its
    parameters, not our flags."""
    try:
        yield
    except errors as exc:
        exc.args = (to_flags(str(exc), params),)
        raise


def compile_notice(problem, runs: int | None = None):
    """Which engine will run ``runs`` runs of ``problem`` (None: a campaign, always the
    kernel), and one line on stderr when that is not the compiled kernel at once: the
    kernel compiles first (once per structure and machine, see mjftc.sim.kernel.codegen),
    or the runs are served by the reference loop while it compiles in the background."""
    from ..sim.engine import choose_engine

    engine = "kernel" if runs is None else choose_engine(problem, runs)
    why = problem.reference_only
    if why is not None:
        typer.echo(f"note: {why}: the numpy reference loop runs it (seconds per run)",
                   err=True)
    elif engine == "reference":
        from ..sim.kernel.background import background_enabled

        bgc = ("while the kernel compiles in the background for later commands"
               if background_enabled() else "(MJFTC_BACKGROUND_COMPILE=0: no compile)")
        typer.echo("note: this system's kernel is not compiled yet: the numpy reference loop "
                   f"runs it (agrees with the kernel to 1e-9) {bgc}", err=True)
    elif not _kernel_compiled(problem, campaign=runs is None):
        typer.echo("note: compiling the simulation kernel for this system's structure (once, "
                   "about a minute on 2 cores; cached afterwards)", err=True)
    return engine


def _kernel_compiled(problem, campaign: bool) -> bool:
    """Whether the kernel that will run ``problem`` is compiled: for a campaign the one
    :func:`mjftc.campaign.runner._specialized` picks (asked first: when the specialised
    kernel is compiled, the general kernel's module need not be imported to ask, 0.1 s of
    the campaign's start on its critical path, measured), otherwise the general one."""
    from ..sim.engine import kernel_cached, structure
    from ..sim.kernel.codegen import is_compiled

    if campaign:
        from ..campaign.runner import _specialized

        if _specialized(problem, None):
            return is_compiled(structure(problem, specialize=True)[0])
    return kernel_cached(problem)


def check_out(out: Path, force: bool | None = None):
    """``--out`` is a directory or absent; with ``force`` given (a command that has
    ``--force``), a non-empty directory is refused unless it is True."""
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a directory; choose another path")
    if force is False and out.is_dir() and any(out.iterdir()):
        raise UsageError(f"--out {out}: exists and is not empty; choose a new directory, or "
                         "--force to replace its files (nothing was overwritten)")
