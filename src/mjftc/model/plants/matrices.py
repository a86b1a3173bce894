"""A Markov jump linear plant given by its matrices (``kind = "matrices"``), eq. (17).

``A``, ``B``, ``C``, ``F`` are each one matrix for all modes or a list of one matrix per
mode; ``states``/``units``, ``inputs``/``input_units`` and ``faults``/``fault_units`` name
the columns in files, tables and figures.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import field_validator

from ...components import finite_entries
from .base import PLANTS, PlantParams
from .linear import LinearPlant

__all__ = ["Matrices", "MatricesSection"]


class MatricesSection(PlantParams):
    """``[plant]`` with ``kind = "matrices"``."""

    kind: Literal["matrices"] = "matrices"
    A: list
    B: list
    C: list
    F: list
    states: list[str] | None = None
    units: list[str] | None = None
    inputs: list[str] | None = None
    input_units: list[str] | None = None
    faults: list[str] | None = None
    fault_units: list[str] | None = None

    @field_validator("A", "B", "C", "F")
    @classmethod
    def _fin(cls, v, info):
        return finite_entries(v, f"plant.{info.field_name}")


def _stack(M, N: int, name: str) -> np.ndarray:
    from ...errors import ScenarioError

    try:
        a = np.asarray(M, dtype=float)
    except (TypeError, ValueError):
        raise ScenarioError(f"plant.{name}: not a numeric matrix (ragged rows or non-numbers); "
                            "give a list of rows of numbers, or one such matrix per mode") from None
    if a.ndim == 2:
        a = np.repeat(a[None], N, axis=0)
    if a.ndim != 3 or a.shape[0] != N:
        raise ScenarioError(f"plant.{name}: give one matrix for all modes or a list of {N} "
                            f"matrices (one per mode); got an array of shape {a.shape}")
    return a


@PLANTS.register
class Matrices(LinearPlant):
    """Any Markov jump linear plant by its per-mode matrices."""

    name = "matrices"
    Params = MatricesSection
    summary = "x' = A_i x + B_i (u + f) + F_i g, y = C_i x, matrices given per mode"

    @classmethod
    def system(cls, params, generator):
        from ...errors import ScenarioError
        from ..system import MarkovJumpSystem

        N = generator.n_modes
        A, B, C, F = (_stack(getattr(params, k), N, k) for k in ("A", "B", "C", "F"))
        n = A.shape[1]
        names = tuple(params.states) if params.states else tuple(f"x{i + 1}" for i in range(n))
        units = tuple(params.units) if params.units else ("",) * len(names)
        if len(units) != len(names):
            raise ScenarioError(f"plant.units: {len(units)} units for {len(names)} states")
        return MarkovJumpSystem(A, B, C, F, generator, names, units,
                                tuple(params.inputs or ()), tuple(params.input_units or ()),
                                tuple(params.faults or ()), tuple(params.fault_units or ()))
