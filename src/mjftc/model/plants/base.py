"""What every plant kind is: a ``[plant]`` section that builds the per-mode system (17).

A plant kind is a subclass of :class:`Plant` registered in :data:`PLANTS`: its ``Params``
(the scenario's ``[plant]`` section when ``kind`` names it) and :meth:`Plant.system`, which
turns them and the mode generator into a :class:`~mjftc.model.system.MarkovJumpSystem`
(matrices per mode, names and units of states, inputs and fault channels), a numpy
``rhs(system, mode, x, v, g)`` and the kernel code of one control interval: ``emit_step(e,
ctx)`` on the regular grid, and ``emit_bu`` and ``emit_segment`` for the kernel's generic
branch (blocks in which a lane switches mode inside the interval, or per-run signals). The
packaged kinds are linear per mode, x' = A_i x + B_i (u + f) + F_i g
(:class:`~mjftc.model.plants.linear.LinearPlant`); the generic branch's forcing at a lane's
stage times is still written for that linear form in the template.
"""

from __future__ import annotations

from typing import ClassVar

from ...components import Component, Registry, Strict

__all__ = ["PLANTS", "Plant", "PlantParams"]

#: every plant kind, by ``plant.kind``
PLANTS = Registry("plant kind", "plant", "kind", "quadrotor")


class PlantParams(Strict):
    """Base of the ``[plant]`` sections."""

    kind: str


class Plant(Component):
    """A plant kind: ``system(params, generator)`` builds its MarkovJumpSystem."""

    Params: ClassVar[type[PlantParams]]
    #: whether the generated kernel has code for this kind (False: only the numpy reference
    #: loop, :mod:`mjftc.sim.reference`, can run it)
    kernel: ClassVar[bool] = False

    @classmethod
    def system(cls, params, generator):
        """The :class:`~mjftc.model.system.MarkovJumpSystem` of ``params`` with the validated
        ``generator`` (its mode count); raises ScenarioError naming the bad field. It is the
        flight computer's design model (eq. (17)); the plant itself may have more states."""
        raise NotImplementedError

    @classmethod
    def imu_channels(cls, params):
        """Indices of (angles, body rates) in y when the plant measures them, else None
        (``[sensors] model = "imu"`` needs them)."""
        return None

    @classmethod
    def loop(cls, problem):
        """The plant as the numpy reference loop runs it: an object with ``state_names``,
        ``state_units``, ``command_names``, ``imu_channels`` (indices of the measured angles
        and body rates in y, or None), ``uses_known_input``, ``initial_state(x0)``,
        ``measure(mode, xp)`` (the y the computer would see from ideal sensors),
        ``actuate(u, f_bar)`` -> (command held over the interval, saturated) and
        ``rhs(mode, xp, command, f, g)`` (modes 0-based)."""
        raise NotImplementedError
