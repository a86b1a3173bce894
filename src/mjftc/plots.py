"""Moved to :mod:`mjftc.report.figures`; this name is an alias of it only for
``sim/result.py`` (which imports ``..plots``) until that import names the new place."""

import sys

from .report import figures as _moved

sys.modules[__name__] = _moved
