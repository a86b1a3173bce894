"""Writing a gains file (format ``mjftc-gains/1``, see :mod:`mjftc.estimation.gains`):
``mjftc design``'s output and a run directory's ``gains.json``."""

from __future__ import annotations

import json
from pathlib import Path

from ..estimation.gains import ObserverGains
from ..io import atomic_write_text

__all__ = ["save_gains"]


def save_gains(gains: ObserverGains, path) -> None:
    """Write atomically (temporary name, then rename)."""
    atomic_write_text(Path(path), json.dumps(gains.to_json(), indent=1) + "\n")
