"""What every controller law is: the second-order form of eq. (29) and the input of (34)-(35).

Per axis a of x1' = x2, x2' = A21 x1 + A22 x2 + B2 (u + f) + F2 g (eq. (29)), with the
constant set-point x_d, the tracking error z1 = x1 - x_d and its rate z1' = x2. A law gives
a desired acceleration a_des(z1, z1') per axis; the input is (eqs. (34)-(35), mode i the one
the flight computer believes, estimates in place of the state)

    u = B2_i^+ (a_des - A21_i xhat1 - A22_i xhat2 - F2_i ghat) - f(t).

A law is a subclass of :class:`ControllerLaw` registered in :data:`CONTROLLERS`: its
``Params`` (the scenario's ``[controller]`` section when ``law`` names it), ``accel`` (numpy,
the reference), and ``emit`` (the same arithmetic as lines of the generated kernel).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import ClassVar

import numpy as np
from pydantic import Field

from ..components import Component, Registry, Strict
from ..model.system import SecondOrderForm

__all__ = ["CONTROLLERS", "ControllerLaw", "ControllerParams", "ReachingGains", "sat", "axes"]

#: every controller law, by ``controller.law``
CONTROLLERS = Registry("controller law", "controller", "law", "nftsm")


class ControllerParams(Strict):
    """Base of the ``[controller]`` sections; each law's model fixes ``law`` to its name."""

    law: str


class ReachingGains(ControllerParams):
    """The reaching phase of a sliding surface s: s' = -epsilon s - eta sat(s / phi). Laws
    on a surface share these gains (and keep them when a scenario switches between them)."""

    epsilon: float = Field(30.0, ge=0, description="1/s, reaching rate of s (paper: 0.1)")
    eta: float = Field(0.0, ge=0, description="rad/s^2, switching gain (0: off, as the paper)")
    boundary_layer: float = Field(0.05, gt=0, description="rad, width phi of sat(s/phi)")


def axes(v, k: int, name: str) -> np.ndarray:
    """One value per axis from a number or a list of k numbers."""
    from ..errors import ScenarioError

    a = np.full(k, float(v)) if np.ndim(v) == 0 else np.asarray(v, float)
    if a.shape != (k,):
        raise ScenarioError(f"controller.{name}: {len(a)} values for {k} axes; give one per "
                            "axis or a single number")
    return a.copy()


def sat(x):
    """sat(x) = min(1, max(-1, x)), the boundary-layer saturation (numpy)."""
    return np.clip(x, -1.0, 1.0)


class ControllerLaw(Component):
    """A controller law on the second-order form (module docstring).

    Subclasses set ``name``, ``Params``, ``kernel_names`` and implement
    :meth:`kernel_values`, :meth:`accel` and :meth:`emit`.

    Parameters
    ----------
    params : ControllerParams
        The law's section of the scenario.
    second_order : SecondOrderForm
        The plant's split x = [x1; x2] (eq. (29)), per mode.
    xd : array (k,)
        The set-point of x1.
    """

    Params: ClassVar[type[ControllerParams]]
    #: names of the per-axis numbers the kernel reads (rows of :meth:`kernel_values`)
    kernel_names: ClassVar[tuple[str, ...]] = ()
    #: False for a law with no kernel code (it runs on the numpy reference loop only)
    kernel: ClassVar[bool] = True
    #: True for a law with one state per axis in the kernel: its ``emit`` reads ``cs_{a}``
    #: (zero at the first sample) and assigns the next sample's value to it
    kernel_state: ClassVar[bool] = False

    def __init__(self, params: ControllerParams, second_order: SecondOrderForm, xd):
        self.params = params
        self.so = second_order
        self.k = second_order.k
        self.xd = np.asarray(xd, float)

    # ------------------------------------------------------------------ numbers and code
    def kernel_values(self) -> np.ndarray:
        """(len(kernel_names), k) floats, row j the value ``kernel_names[j]`` per axis."""
        raise NotImplementedError

    def accel(self, z1: np.ndarray, z1d: np.ndarray) -> np.ndarray:
        """Desired acceleration a_des per axis from z1 = x1 - x_d and z1' (numpy)."""
        raise NotImplementedError

    @classmethod
    def emit(cls, a: int, v: Callable[[str], str]) -> list[str]:
        """Kernel lines that set ``ad_{a}`` (the desired acceleration of axis a) from
        ``z1_{a}`` and ``z1d_{a}``; ``v(name)`` is the variable holding the value
        ``name`` of :attr:`kernel_names` for this axis. The lines run inside a loop over
        lanes, in numba; ``math``, ``abs``, ``min``, ``max`` and ``_spow(x, a)`` (x^a for
        x > 0, vectorisable) are available. Temporary names must not end in ``_<digit>``."""
        raise NotImplementedError

    # ------------------------------------------------------------------ state
    def fresh(self, Ts: float) -> ControllerLaw:
        """The law one flight computer runs at period Ts: itself for a memoryless law; a
        copy with its own state for a law that has some (control/nftsm_st.py)."""
        return self

    def reset(self) -> None:
        """Back to the initial state (nothing for a memoryless law)."""

    # ------------------------------------------------------------------ reference step
    def step(self, xhat, ghat, mode: int, f=0.0) -> np.ndarray:
        """The input u (eqs. (34)-(35)) from the estimates, the mode (0-based) the flight
        computer believes, and the known input-channel signal f (its average over the
        coming control interval)."""
        so, k = self.so, self.k
        xhat = np.asarray(xhat, float)
        x1, x2 = xhat[:k], xhat[k:2 * k]
        ades = self.accel(x1 - self.xd, x2)
        rhs = ades - so.A21[mode] @ x1 - so.A22[mode] @ x2 - so.F2[mode] @ np.asarray(ghat)
        return so.B2pinv[mode] @ rhs - f

    @classmethod
    def code_id(cls) -> str:
        """The law's kernel code for one axis (what a compiled kernel depends on)."""
        return "\n".join(cls.emit(0, lambda nm: f"v_{nm}_0"))
