"""What every plant kind is: a ``[plant]`` section that builds the per-mode system (17).

A plant kind is a subclass of :class:`Plant` registered in :data:`PLANTS`: its ``Params``
(the scenario's ``[plant]`` section when ``kind`` names it) and :meth:`Plant.system`, which
turns them and the mode generator into a :class:`~mjftc.model.system.MarkovJumpSystem`
(matrices per mode, names and units of states, inputs and fault channels), a numpy
``rhs(system, mode, x, v, g)`` and ``emit_step(e, ctx)``, the kernel code of one control
interval. The packaged kinds are linear per mode, x' = A_i x + B_i (u + f) + F_i g
(:class:`~mjftc.model.plants.linear.LinearPlant`). The kernel's generic branch (blocks in
which a lane switches mode inside the interval, or per-run signals) is still written for
that linear form in the template.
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

    @classmethod
    def system(cls, params, generator):
        """The :class:`~mjftc.model.system.MarkovJumpSystem` of ``params`` with the validated
        ``generator`` (its mode count); raises ScenarioError naming the bad field."""
        raise NotImplementedError
