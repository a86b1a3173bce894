"""Property: whatever a scenario document holds, loading and validating it (schema, the
problem's assembly, the resource estimate) raises only mjftc's own error types, never a
TypeError, RecursionError, OverflowError or MemoryError; a document that passes is
usable (its problem is built). Documents are generated from the schema (every field of
the resolved base scenario, with values of each field's type) and mutated (wrong types,
extra keys, removed keys, deep nesting, huge and non-finite numbers). No simulation.
"""

from __future__ import annotations

import copy

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_bad_input_catalogue import BASE

from mjftc.errors import MjftcError
from mjftc.io import MAX_NESTING, parse_input
from mjftc.scenario.schema import scenario_dict, scenario_from_dict

pytest.importorskip("hypothesis")

#: every field of the schema, defaults written out (the resolved base scenario)
FULL = scenario_dict(scenario_from_dict(copy.deepcopy(BASE), "base"))


def _paths(doc, prefix=()):
    """Every path (tuple of keys and indices) into ``doc``."""
    yield prefix
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from _paths(v, (*prefix, i))


PATHS = [p for p in _paths(FULL) if p]

scalars = st.one_of(
    st.text(max_size=12), st.booleans(),
    st.integers(min_value=-2**80, max_value=2**80),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([1e308, -1e308, 1e9, 0.0, -1.0, "?", "1.0", "nan", "t", "sin(t)"]),
)


def _deep(n):
    x = 1.0
    for _ in range(n):
        x = [x]
    return x


values = st.one_of(
    scalars,
    st.lists(scalars, max_size=4),
    st.lists(st.lists(scalars, max_size=3), max_size=3),
    st.dictionaries(st.text(max_size=6), scalars, max_size=3),
    st.integers(min_value=1, max_value=3 * MAX_NESTING).map(_deep),
)


def _like(v):
    """A value of the type of ``v`` (the schema's type at that field)."""
    if isinstance(v, bool):
        return st.booleans()
    if isinstance(v, int):
        return st.integers(min_value=-10, max_value=10**6)
    if isinstance(v, float):
        return st.floats(min_value=-1e6, max_value=1e6, allow_nan=False)
    if isinstance(v, list) and v:
        return st.lists(_like(v[0]), min_size=max(0, len(v) - 1), max_size=len(v) + 1)
    return st.just(v)


def _put(doc, path, value, op):
    d = doc
    for k in path[:-1]:
        d = d[k]
    k = path[-1]
    if op == "delete":
        if isinstance(d, dict):
            d.pop(k, None)
    elif op == "extra" and isinstance(d, dict):
        d[f"{k}_extra"] = value
    else:
        d[k] = value


@st.composite
def documents(draw):
    doc = copy.deepcopy(FULL)
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(PATHS))
        try:
            cur = doc
            for k in path:
                cur = cur[k]
        except (KeyError, IndexError, TypeError):
            continue  # an earlier mutation removed it
        op = draw(st.sampled_from(["like", "value", "delete", "extra"]))
        v = draw(_like(cur)) if op == "like" else draw(values)
        _put(doc, path, v, op)
    return doc


def _validate(doc):
    from mjftc.scenario.assemble import build_problem
    from mjftc.sim.budget import check_budget, estimate

    pb = build_problem(scenario_from_dict(doc, "fuzz"))
    check_budget(estimate(pb, 10), pb, 10)


@settings(max_examples=150, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(documents())
def test_only_our_errors_come_out(doc):
    try:
        _validate(doc)
    except MjftcError as exc:
        msg = str(exc)
        assert msg and "\n" not in msg, msg
        assert "Traceback" not in msg


@settings(max_examples=40, deadline=None, derandomize=True)
@given(st.integers(0, 3 * MAX_NESTING), st.sampled_from(["[", "{a = "]))
def test_nesting_limit_on_the_document_text(depth, opener):
    """TOML text nested ``depth`` levels: parsed when within MAX_NESTING, else our error
    naming the limit (the count of brackets is the reference)."""
    import tomllib

    from mjftc.errors import ScenarioError

    close = "]" if opener == "[" else "}"
    text = "x = " + opener * depth + "1" + close * depth + "\n"
    levels = depth + 1  # the document's own table, then each array or inline table
    try:
        parse_input(text, tomllib.loads, "doc.toml", "scenario file", ScenarioError,
                    (tomllib.TOMLDecodeError,), "TOML")
        assert levels <= MAX_NESTING
    except ScenarioError as exc:
        assert levels > MAX_NESTING and f"deeper than {MAX_NESTING}" in str(exc)
