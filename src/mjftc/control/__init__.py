"""Controller laws: one module each, all registered in :data:`CONTROLLERS`."""

from . import nftsm  # noqa: F401, I001  (registers the packaged laws, the paper's first)
from . import baselines  # noqa: F401, I001
from .base import CONTROLLERS, ControllerLaw, ControllerParams, ReachingGains, axes, sat

#: the laws that come with mjftc (one compiled kernel serves them all)
PACKAGED: tuple[str, ...] = CONTROLLERS.names()

from . import nftsm_st  # noqa: F401, E402  (numpy loop only: not in the kernel's laws)

__all__ = ["CONTROLLERS", "PACKAGED", "ControllerLaw", "ControllerParams", "ReachingGains", "axes",
           "sat"]
