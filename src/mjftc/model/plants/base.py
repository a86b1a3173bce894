"""What every plant kind is: a ``[plant]`` section that builds the per-mode system (17).

A plant kind is a subclass of :class:`Plant` registered in :data:`PLANTS`: its ``Params``
(the scenario's ``[plant]`` section when ``kind`` names it) and :meth:`Plant.system`, which
turns them and the mode generator into a :class:`~mjftc.model.system.MarkovJumpSystem`
(matrices per mode, names and units of states, inputs and fault channels). The packaged
kinds are linear per mode, x' = A_i x + B_i (u + f) + F_i g; the kernel integrates that form
for each of them (RK4, :mod:`mjftc.sim.kernel.codegen`).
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
