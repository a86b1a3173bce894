"""Names and units of a system in figures and tables: axis labels, legends, column notes.

A plant names its states, inputs and fault channels and gives their units
(:class:`~mjftc.model.system.MarkovJumpSystem`: ``state_names``/``state_units``,
``input_*``, ``fault_*``); every label of report/ is built from them here. The paper's
titles ("Fig. 7: attitude angles") are kept for the quadrotor plant only; another plant gets
a neutral title naming its states.
"""

from __future__ import annotations

import re

__all__ = ["is_paper_plant", "unit", "label", "common_unit", "squared", "times_s", "per_s",
           "estimate_name", "half_names", "half_title"]


def is_paper_plant(scenario) -> bool:
    """True for the quadrotor attitude plant of the paper (its figures keep the paper's
    titles)."""
    return scenario.plant.kind == "quadrotor"


def unit(u: str) -> str:
    """A unit for brackets: ``-`` when the plant gives none."""
    return u or "-"


def label(name: str, u: str) -> str:
    """``name [unit]``."""
    return f"{name} [{unit(u)}]"


def common_unit(units) -> str:
    """The unit several components share (``-`` for none); different units are listed,
    joined by ``|``."""
    distinct = list(dict.fromkeys(u or "-" for u in units))
    return " | ".join(distinct) if distinct else "-"


def _simple(u: str) -> bool:
    return re.fullmatch(r"[A-Za-z]+( [A-Za-z]+)*(/[A-Za-z]+)?", u) is not None


def squared(u: str) -> str:
    """``u``²: each symbol squared for a product of plain symbols (``N m`` -> ``N² m²``,
    ``rad/s`` -> ``rad²/s²``), else ``(u)²``; ``-`` stays ``-``."""
    if u in ("", "-"):
        return "-"
    if " | " in u:
        return " | ".join(squared(p) for p in u.split(" | "))
    if _simple(u):
        return re.sub(r"[A-Za-z]+", lambda m: m[0] + "²", u)
    return f"({u})²"


def times_s(u: str) -> str:
    """``u s`` (an integral over time); ``s`` for a dimensionless ``u``."""
    if u in ("", "-"):
        return "s"
    if " | " in u:
        return " | ".join(times_s(p) for p in u.split(" | "))
    return f"{u} s" if _simple(u) or "²" in u else f"({u}) s"


def per_s(u: str) -> str:
    """``u/s`` (a rate); ``1/s`` for a dimensionless ``u``."""
    if u in ("", "-"):
        return "1/s"
    if " | " in u:
        return " | ".join(per_s(p) for p in u.split(" | "))
    return f"{u}/s" if "/" not in u and _simple(u) else f"({u})/s"


def estimate_name(name: str) -> str:
    """The estimate of fault channel ``name``: ``g1`` -> ``ĝ1``, ``g_roll`` -> ``ĝ_roll``,
    another name ``name`` -> ``name est.``."""
    return "ĝ" + name[1:] if name.startswith("g") else f"{name} est."


def half_names(res, which: str) -> tuple[str, ...]:
    """Names of the first (``"x1"``) or second (``"x2"``) half of the states of a result's
    system (its second-order form x = [x1; x2])."""
    sysm, k = res.problem.system, res.problem.second_order.k
    idx = range(k) if which == "x1" else range(k, 2 * k)
    return tuple(sysm.state_names[i] for i in idx)


def half_title(res, which: str, paper: str, fig: str = "", suffix: str = "") -> str:
    """``paper`` (the paper's title) for the quadrotor plant; for another plant a neutral
    title naming the states of that half, ``{fig} layout: x1 states (a, b){suffix}``
    (``fig``: the paper's figure number whose layout it follows, or empty)."""
    if is_paper_plant(res.problem.scenario):
        return paper
    head = f"{fig} layout: " if fig else ""
    return f"{head}{which} states ({', '.join(half_names(res, which))}){suffix}"
