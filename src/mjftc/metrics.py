"""Moved to :mod:`mjftc.analysis.metrics`; this name is an alias of it only for
``sim/result.py`` (which imports ``..metrics``) until that import names the new place."""

import sys

from .analysis import metrics as _moved

sys.modules[__name__] = _moved
