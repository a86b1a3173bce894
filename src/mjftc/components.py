"""Registries of components: plant kinds, observer laws, controller laws.

A component is one class in one module. It names itself (``name``), brings its parameter
model (``Params``, a pydantic model: the scenario's section when ``kind`` / ``law`` names
it), a plain numpy ``step`` (the reference implementation, what :class:`~mjftc.FlightComputer`
runs) and the code the kernel generator inlines for it. The scenario schema, the CLI's
choices, ``compare``'s lists and the generated kernel are all read from these registries, so
adding a law is one class and one ``register`` call::

    from mjftc.control import CONTROLLERS, ControllerLaw

    @CONTROLLERS.register
    class SaturatedPD(ControllerLaw):
        name = "satpd"
        ...
"""

from __future__ import annotations

import difflib
from typing import Any, ClassVar

from pydantic import BaseModel, ConfigDict, field_validator

__all__ = ["Strict", "Registry", "Component", "finite_entries"]


def finite_entries(v, where: str):
    """``v`` (nested lists) unchanged if every float in it is finite; ValueError otherwise."""
    import math

    def walk(x):
        if isinstance(x, list):
            for y in x:
                walk(y)
        elif isinstance(x, float) and not math.isfinite(x):
            raise ValueError(f"non-finite entry {x!r} in {where}; every entry must be finite")
    walk(v)
    return v


#: integers beyond 64 bits overflow the arrays they index or seed
INT_LIMIT = 2**63 - 1
#: the largest magnitude of a finite number in a scenario: no physical quantity of an
#: attitude loop comes near it, and 1e308 in a matrix gives NaN gains, not an error
FLOAT_LIMIT = 1e15


def _bounded(x, where: str) -> None:
    """ValueError naming the first integer beyond 64 bits, finite float beyond FLOAT_LIMIT
    or ragged list of lists (a matrix with rows of unequal length) in ``x`` (nested lists
    and tables)."""
    import math

    stack = [(x, where)]
    while stack:
        y, at = stack.pop()
        if isinstance(y, (list, tuple)):
            subs = [len(z) for z in y if isinstance(z, (list, tuple))]
            if any(isinstance(z, bool) for z in y):
                raise ValueError(f"{at} holds a boolean ({[z for z in y][:6]}); give numbers "
                                 "(true/false are not 1/0 here)")
            numeric = all(isinstance(z, (list, tuple, int, float)) for z in y)
            if subs and numeric and (len(subs) != len(y) or len(set(subs)) > 1):
                shape = [len(z) if isinstance(z, (list, tuple)) else "number" for z in y]
                raise ValueError(f"ragged rows in {at} (lengths {shape[:8]}); every row "
                                 "of a matrix needs the same number of entries")
            stack.extend((z, f"{at}[{i}]") for i, z in enumerate(y))
        elif isinstance(y, dict):
            stack.extend((z, f"{at}.{k}") for k, z in y.items())
        elif isinstance(y, bool):
            continue
        elif isinstance(y, int) and abs(y) > INT_LIMIT:
            raise ValueError(f"{at} = {y} is beyond 64 bits; give an integer of at most "
                             f"{INT_LIMIT}")
        elif isinstance(y, float) and math.isfinite(y) and abs(y) > FLOAT_LIMIT:
            raise ValueError(f"{at} = {y!r} is beyond the limit {FLOAT_LIMIT:g} of a "
                             "scenario's numbers; give a value in physical units")


class Strict(BaseModel):
    """Base of every scenario section: unknown keys are errors, assignments are validated,
    and types are strict: a number must be a TOML number (no numeric strings, no booleans
    as numbers, no float where an integer belongs); an integer fits 64 bits and a finite
    number is at most FLOAT_LIMIT in magnitude. Fields that take a string among numbers
    (a ``"?"`` entry) say so in their type (``float | Literal["?"]``)."""

    model_config = ConfigDict(extra="forbid", validate_assignment=True, strict=True)

    @field_validator("*", mode="before")
    @classmethod
    def _limits(cls, v, info):
        _bounded(v, info.field_name)
        return v


class Registry:
    """Named component classes of one kind, selected in a scenario by the field ``key``.

    Parameters
    ----------
    what : str
        What the components are, for messages ("controller law").
    section : str
        The scenario section ("controller").
    key : str
        The selecting field of the section ("law" or "kind").
    default : str
        The component a section without ``key`` gets.
    """

    def __init__(self, what: str, section: str, key: str, default: str):
        self.what, self.section, self.key, self.default = what, section, key, default
        self._items: dict[str, type] = {}

    def register(self, cls: type) -> type:
        """Add ``cls`` (usable as a class decorator); a name is registered once."""
        name = cls.name
        params = getattr(cls, "Params", None)
        if not (isinstance(params, type) and issubclass(params, BaseModel)):
            raise TypeError(f"{cls.__name__}.Params must be a pydantic model")
        if self.key not in params.model_fields:
            raise TypeError(f"{cls.__name__}.Params needs the field {self.key!r}")
        old = self._items.get(name)
        if old is not None and old is not cls:
            raise ValueError(f"{self.what} {name!r} is registered already ({old.__qualname__})")
        self._items[name] = cls
        return cls

    def unregister(self, name: str) -> None:
        """Remove a component (tests that register their own)."""
        self._items.pop(name, None)

    def names(self) -> tuple[str, ...]:
        return tuple(self._items)

    def __contains__(self, name: object) -> bool:
        return name in self._items

    def get(self, name: str) -> type:
        """The class registered as ``name``; ``KeyError`` with a "did you mean" message."""
        try:
            return self._items[name]
        except KeyError:
            raise KeyError(self.unknown(name)) from None

    def unknown(self, name: Any) -> str:
        near = difflib.get_close_matches(str(name), list(self._items), n=1)
        hint = f"did you mean {near[0]!r}? " if near else ""
        return f"unknown {self.what} {name!r}; {hint}valid: {', '.join(self._items)}"

    def validate(self, value: Any) -> BaseModel:
        """A section (dict or Params instance) -> the Params instance of its component.

        Used as a pydantic ``before`` validator: a ``ValueError`` becomes a one-line error
        naming the section; errors inside the section keep their location.
        """
        if isinstance(value, BaseModel):
            if type(value) not in [c.Params for c in self._items.values()]:
                raise ValueError(f"{type(value).__name__} is not the parameter model of a "
                                 f"registered {self.what}")
            return value
        if not isinstance(value, dict):
            raise ValueError(f"must be a table ([{self.section}]) with {self.key} = ...")
        name = value.get(self.key, self.default)
        if name not in self._items:
            raise ValueError(self.unknown(name))
        return self._items[name].Params.model_validate({**value, self.key: name})

    def params_for(self, name: str, source: BaseModel | None = None) -> BaseModel:
        """Parameters of component ``name``, taking from ``source`` (another component's
        parameters) every field the two models share; the rest at their defaults."""
        cls = self.get(name).Params
        shared = {}
        if source is not None:
            shared = {k: getattr(source, k) for k in type(source).model_fields
                      if k in cls.model_fields and k != self.key}
        return cls.model_validate({**shared, self.key: name})


class Component:
    """Base of plants, observer laws and controller laws: a name and a parameter model."""

    name: ClassVar[str]
    Params: ClassVar[type[BaseModel]]
    #: one line for ``mjftc`` listings
    summary: ClassVar[str] = ""
