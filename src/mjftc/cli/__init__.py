"""The command line (``mjftc``): :mod:`.app` builds it from one module per command."""

from .app import app, main

__all__ = ["app", "main"]
