"""``mjftc --version`` and the command line every result records (:mod:`mjftc.provenance`).

The command recorded is the one the user typed, rebuilt from the parsed parameters that came
from the command line (``mjftc simulate paper --out r --seed 3``), so it is the same whether
the console script or a test's ``CliRunner`` ran it; defaults left out.
"""

from __future__ import annotations

import functools
import shlex
from typing import Annotated

import typer

from .. import provenance

__all__ = ["record_commands", "version_option", "command_line"]


def _current_context():
    """The click context of the running command (typer >= 0.2x vendors click as
    ``typer._click``; older typers use click itself)."""
    try:
        from typer._click.globals import get_current_context
    except ImportError:  # pragma: no cover - a typer that uses click
        from click import get_current_context
    return get_current_context(silent=True)


def command_line(ctx) -> str:
    """The command of ``ctx`` as typed: its path and the parameters given on the command line
    (or by the environment), in the command's order."""
    words = ctx.command_path.split()
    words[0] = "mjftc"
    for p in ctx.command.params:
        src = ctx.get_parameter_source(p.name)
        if getattr(src, "name", None) not in ("COMMANDLINE", "ENVIRONMENT"):
            continue
        v = ctx.params.get(p.name)
        if p.param_type_name == "argument":
            words.append(str(v))
        elif getattr(p, "is_flag", False) and isinstance(v, bool):
            if v:
                words.append(p.opts[0])
            elif p.secondary_opts:
                words.append(p.secondary_opts[0])
        elif getattr(p, "multiple", False) and isinstance(v, (list, tuple)):
            for x in v:  # a repeated option (sweep's --set) as typed, once per value
                words += [p.opts[0], str(x)]
        else:
            words += [p.opts[0], str(v)]
    return shlex.join(words)


def _recorded(fn):
    @functools.wraps(fn)
    def wrapper(*a, **kw):
        ctx = _current_context()
        cmd = command_line(ctx) if ctx is not None else None
        with provenance.recording(cmd):
            return fn(*a, **kw)

    return wrapper


def record_commands(app: typer.Typer) -> None:
    """Run every registered command of ``app`` inside :func:`mjftc.provenance.recording`."""
    for info in app.registered_commands:
        info.callback = _recorded(info.callback)


def _version(value: bool):
    if value:
        typer.echo(f"mjftc {provenance.version()}")
        raise typer.Exit(0)


def version_option(app: typer.Typer) -> None:
    """``mjftc --version``: the version every result records."""

    @app.callback()
    def _root(version: Annotated[bool, typer.Option(
            "--version", callback=_version, is_eager=True,
            help="print the mjftc version (as every result records it) and exit")] = False):
        """Observer-based fault-tolerant control of Markov jump nonlinear systems."""
