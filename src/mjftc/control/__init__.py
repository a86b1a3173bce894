"""Controller laws: one module each, all registered in :data:`CONTROLLERS`."""

from . import baselines, nftsm  # noqa: F401  (registers the packaged laws)
from .base import CONTROLLERS, ControllerLaw, ControllerParams, axes, sat

#: the laws that come with mjftc (one compiled kernel serves them all)
PACKAGED: tuple[str, ...] = CONTROLLERS.names()

__all__ = ["CONTROLLERS", "PACKAGED", "ControllerLaw", "ControllerParams", "axes", "sat"]
