"""The points of a parameter sweep: ``--set KEY=VALUES`` parsed, the grid, and the scenario of
each point.

KEY is a dotted path into the resolved scenario (every default written out, as ``mjftc
show`` prints it): ``observer.zeta``, ``controller.epsilon``, ``simulation.control_rate``,
list entries by 0-based index as in the scenario's error messages
(``plant.effectiveness[2][0]``: mode 3's first actuator), plus ``markov.rate_scale``, every
rate of the generator times a factor (the diagonal too, so rows still sum to zero; the
jump chain is unchanged and, on common random numbers, each run's holding times are its
unscaled ones divided by the factor: ``rng.exponential(1 / q)`` scales).

VALUES is a list ``0,0.5,1``, a range ``a:b:n`` (n values, ends included, as
``numpy.linspace``) or ``log:a:b:n`` (``numpy.geomspace``). The points are the Cartesian
product of the keys' values (the first key varies slowest), or with ``zip`` the i-th value
of every key together (all lists of one length).

Errors are :class:`~mjftc.errors.UsageError` naming ``set`` and the key or value, raised
before anything is written.
"""

from __future__ import annotations

import difflib
import itertools
import math
import re
from dataclasses import dataclass

import numpy as np

from ..errors import UsageError

__all__ = ["Axis", "parse_set", "parse_values", "parse_key", "grid", "point_scenario",
           "RATE_SCALE", "MAX_POINTS", "key_unit"]

RATE_SCALE = "markov.rate_scale"
#: more points than this is surely a typo (a range of 1e6 values); refused outright
MAX_POINTS = 100_000
#: keys a sweep cannot vary: the seed is the sweep's own (common random numbers), the
#: horizon fixes the store's time axis, the name and description are not numbers
_FIXED = {"simulation.seed": "the seed is the sweep's (--seed): every point runs on the same "
                             "random numbers",
          "simulation.horizon": "every point shares the store's time axis; run one sweep "
                                "per horizon"}

_TOKEN = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)$")


@dataclass(frozen=True)
class Axis:
    """One swept key and its values."""

    key: str
    path: tuple  # of str (table keys) and int (list indices); () for markov.rate_scale
    values: tuple[float, ...]
    integer: bool = False  # the field holds integers (simulation.substeps)


def _bad(spec: str, why: str) -> UsageError:
    return UsageError(f"set={spec!r}: {why}")


def parse_key(key: str, spec: str | None = None) -> tuple:
    """``plant.effectiveness[2][0]`` -> ("plant", "effectiveness", 2, 0)."""
    spec = spec if spec is not None else key
    if key == RATE_SCALE:
        return ()
    path: list = []
    for part in key.split("."):
        m = _TOKEN.match(part)
        if not m:
            raise _bad(spec, f"key {key!r} is not a dotted path (give e.g. observer.zeta or "
                             "plant.effectiveness[2][0])")
        path.append(m.group(1))
        path += [int(i) for i in re.findall(r"\[(\d+)\]", m.group(2))]
    return tuple(path)


def _number(spec: str, text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise _bad(spec, f"value {text!r} is not a number; give a list 0,0.5,1, a range "
                         "a:b:n or log:a:b:n") from None
    if not math.isfinite(v):
        raise _bad(spec, f"value {text!r} is not finite; give finite numbers")
    return v


def _count(spec: str, text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise _bad(spec, f"number of values {text!r} is not an integer; a range is a:b:n "
                         "with n >= 1 values") from None
    if not 1 <= n <= MAX_POINTS:
        raise _bad(spec, f"number of values {n}: give 1 <= n <= {MAX_POINTS}")
    return n


def parse_values(text: str, spec: str | None = None) -> tuple[float, ...]:
    """``0,0.5,1`` | ``a:b:n`` | ``log:a:b:n`` -> the values."""
    spec = spec if spec is not None else text
    t = text.strip()
    if not t:
        raise _bad(spec, "no values; give a list 0,0.5,1, a range a:b:n or log:a:b:n")
    if t.startswith("log:"):
        parts = t[4:].split(":")
        if len(parts) != 3:
            raise _bad(spec, f"{t!r}: a log range is log:a:b:n (n values from a to b)")
        a, b, n = _number(spec, parts[0]), _number(spec, parts[1]), _count(spec, parts[2])
        if a <= 0 or b <= 0:
            raise _bad(spec, f"{t!r}: a log range needs a > 0 and b > 0")
        vals = np.geomspace(a, b, n)
    elif ":" in t:
        parts = t.split(":")
        if len(parts) != 3:
            raise _bad(spec, f"{t!r}: a range is a:b:n (n values from a to b, ends included)")
        vals = np.linspace(_number(spec, parts[0]), _number(spec, parts[1]),
                           _count(spec, parts[2]))
    else:
        vals = [_number(spec, x.strip()) for x in t.split(",")]
    return tuple(float(v) for v in vals)


def _lookup(doc: dict, path: tuple, spec: str, key: str):
    """The value at ``path`` in the resolved scenario ``doc`` (UsageError naming the first
    step that is not there, with the valid names or the list's length)."""
    node, where = doc, ""
    for step in path:
        if isinstance(step, int):
            if not isinstance(node, list):
                raise _bad(spec, f"{where} is not a list; remove [{step}] from {key!r}")
            if step >= len(node):
                raise _bad(spec, f"{where}[{step}]: index out of range ({where} has "
                                 f"{len(node)} entries, indices 0..{len(node) - 1})")
            node = node[step]
            where = f"{where}[{step}]"
        else:
            if not isinstance(node, dict):
                raise _bad(spec, f"{where} is a value, not a table; {key!r} goes too deep")
            if step not in node:
                names = sorted(node)
                near = difflib.get_close_matches(step, names, n=1, cutoff=0.5)
                here = f"{where}." if where else ""
                hint = (f"did you mean {here}{near[0]}? " if near else "")
                raise _bad(spec, f"unknown key {here}{step} in the scenario; {hint}"
                                 f"keys there: {', '.join(names)} (or {RATE_SCALE})")
            node = node[step]
            where = f"{where}.{step}" if where else step
    return node


def parse_set(spec: str, doc: dict) -> Axis:
    """One ``KEY=VALUES`` against the resolved scenario ``doc``
    (:func:`mjftc.scenario.schema.scenario_dict`)."""
    if "=" not in spec:
        raise _bad(spec, "give KEY=VALUES, e.g. observer.zeta=0,0.5,1")
    key, text = (x.strip() for x in spec.split("=", 1))
    if key in _FIXED:
        raise _bad(spec, f"{key} cannot be swept: {_FIXED[key]}")
    path = parse_key(key, spec)
    values = parse_values(text, spec)
    if not path:
        bad = [v for v in values if v <= 0]
        if bad:
            raise _bad(spec, f"{RATE_SCALE} = {bad[0]:g}: the factor must be > 0")
        return Axis(key, path, values)
    cur = _lookup(doc, path, spec, key)
    if isinstance(cur, bool) or not isinstance(cur, (int, float)):
        what = ("a list" if isinstance(cur, list) else "a table" if isinstance(cur, dict)
                else f"{type(cur).__name__} {cur!r}")
        hint = f"; index it, e.g. {key}[0]" if isinstance(cur, list) else ""
        raise _bad(spec, f"{key} is {what}, not a number{hint}")
    integer = isinstance(cur, int)
    if integer:
        frac = [v for v in values if v != int(v)]
        if frac:
            raise _bad(spec, f"{key} is an integer field; {frac[0]:g} is not an integer")
    return Axis(key, path, values, integer)


def grid(axes: list[Axis], zip_: bool) -> tuple[tuple[int, ...], list[tuple[float, ...]]]:
    """(shape, points): the points in C order of ``shape`` (the first key slowest)."""
    if not axes:
        raise UsageError("set=[]: give at least one --set KEY=VALUES")
    keys = [a.key for a in axes]
    dup = sorted({k for k in keys if keys.count(k) > 1})
    if dup:
        raise UsageError(f"set={dup[0]!r}: the key is given twice; give each key once")
    if zip_:
        lens = {a.key: len(a.values) for a in axes}
        if len(set(lens.values())) != 1:
            shown = ", ".join(f"{k}: {n}" for k, n in lens.items())
            raise UsageError(f"zip=True: every --set needs as many values ({shown})")
        n = len(axes[0].values)
        pts = [tuple(a.values[i] for a in axes) for i in range(n)]
        if len(set(pts)) != n:
            raise UsageError(f"zip=True: a point is given twice ({', '.join(keys)}); give "
                             "each point once")
        return (n,), pts
    for a in axes:
        if len(set(a.values)) != len(a.values):
            raise UsageError(f"set={a.key!r}: a value is given twice; give each value once "
                             "(or --zip for points of several keys)")
    shape = tuple(len(a.values) for a in axes)
    if math.prod(shape) > MAX_POINTS:
        raise UsageError(f"set=...: {math.prod(shape)} points (product of {shape}); give at "
                         f"most {MAX_POINTS}")
    return shape, list(itertools.product(*(a.values for a in axes)))


def point_scenario(doc: dict, axes: list[Axis], values: tuple[float, ...], base_dir, source):
    """The scenario of one point: ``doc`` (the resolved base scenario) with each key set to
    its value, markov.rate_scale applied last, validated by the schema (a ScenarioError
    names the point)."""
    import copy

    from ..scenario.schema import scenario_from_dict

    d = copy.deepcopy(doc)
    scale = 1.0
    for ax, v in zip(axes, values, strict=True):
        if not ax.path:
            scale = v
            continue
        node = d
        for step in ax.path[:-1]:
            node = node[step]
        node[ax.path[-1]] = int(v) if ax.integer else float(v)
    if scale != 1.0:
        d["markov"]["generator"] = [[float(x) * scale for x in row]
                                    for row in d["markov"]["generator"]]
    return scenario_from_dict(d, source, base_dir)


_UNIT = re.compile(r"^(1/)?[A-Za-z]{1,3}(\^\d)?( [A-Za-z]{1,3}(\^\d)?)*(/[A-Za-z]{1,3}(\^\d)?)?$")


def key_unit(axis: Axis, scenario) -> str:
    """The unit of a swept key, from its schema field's description (``"s, FAFE derivative
    weight"`` -> ``s``); ``-`` when it names none (markov.rate_scale: a factor)."""
    from pydantic import BaseModel

    node, desc = scenario, None
    for step in axis.path:
        if isinstance(step, int):
            continue  # a list entry: the list field's unit
        if not isinstance(node, BaseModel):
            return "-"
        f = type(node).model_fields.get(step)
        desc = f.description if f is not None else None
        node = getattr(node, step, None)
    if not desc:
        return "-"
    head = desc.split(",")[0].strip()
    return head if _UNIT.match(head) and head.split()[0] not in ("per", "the", "of") else "-"
