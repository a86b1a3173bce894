"""Reading a gains file (format ``mjftc-gains/1``, see :mod:`mjftc.estimation.gains`).

The parsing and validation are the pure :func:`~mjftc.estimation.gains.gains_from_json`;
this module only reads the file, so the numerics never touch a file.
"""

from __future__ import annotations

import json
from pathlib import Path

from ..errors import GainsError
from ..estimation.gains import ObserverGains, gains_from_json
from ..io import parse_input, read_input_text

__all__ = ["load_gains"]


def load_gains(path, system=None) -> ObserverGains:
    """Read a gains file; with ``system``, also check that its shapes fit."""
    path = Path(path)
    try:
        text = read_input_text(path, "gains file", GainsError)
    except FileNotFoundError:
        raise GainsError(f"gains file {str(path)!r} not found; give an existing file or make "
                         "one with 'mjftc design'") from None
    data = parse_input(text, json.loads, path, "gains file", GainsError,
                       (json.JSONDecodeError,), "JSON")
    g = gains_from_json(data, where=f"gains file {path.name}")
    if system is not None:
        g.check_fits(system, where=f"gains file {path.name}")
    return g
