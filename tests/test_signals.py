"""Safe expressions: compiled programs against Python's own evaluation of the same text."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mjftc.errors import ScenarioError
from mjftc.model.signals import compile_signals

NS = {"sin": math.sin, "cos": math.cos, "exp": math.exp, "tanh": math.tanh, "abs": abs,
      "pi": math.pi, "e": math.e}


def ev(expr, t, named=None, params=()):
    s = compile_signals(named or {}, {"g": [expr]}, list(params))
    return s.evaluate("g", t)[:, 0]


def test_paper_signals_piecewise():
    named = {
        "fa": [{"until": 0.5, "expr": "0"}, {"until": 2.0, "expr": "t*exp(-0.8*t)"},
               {"expr": "0.8*sin(pi*t)"}],
        "w": [{"until": 2.0, "expr": "0"}, {"expr": "exp(-0.8*t)"}],
    }
    t = np.array([0.0, 0.49, 0.5, 1.0, 1.999, 2.0, 3.3, 10.0])
    got = ev("fa + w", t, named)
    fa = np.where(t < 0.5, 0, np.where(t < 2, t * np.exp(-0.8 * t), 0.8 * np.sin(np.pi * t)))
    w = np.where(t < 2, 0, np.exp(-0.8 * t))
    np.testing.assert_allclose(got, fa + w, rtol=1e-15, atol=1e-15)


@pytest.mark.parametrize("bad, words", [
    ("__import__('os').system('true')", "only calls like"),
    ("t.real", "not allowed"),
    ("[1, 2]", "not allowed"),
    ("tt + 1", "did you mean 't'"),
    ("sin(t, t)", "not allowed"),
    ("1 +", "cannot parse"),
    ("t if t else 1", "not allowed"),
    ("'abc'", "not a number"),
])
def test_rejects_unsafe_or_wrong(bad, words):
    with pytest.raises(ScenarioError, match=words):
        ev(bad, np.array([0.0]))


def test_piece_breaks_must_increase():
    with pytest.raises(ScenarioError, match="must increase|not after"):
        compile_signals({"a": [{"until": 2, "expr": "1"}, {"until": 1, "expr": "2"},
                               {"expr": "3"}]}, {"g": ["a"]}, [])


def test_parameters_are_variables():
    s = compile_signals({}, {"g": ["amp*sin(t) + onset"]}, ["amp", "onset"])
    v = s.evaluate("g", np.array([1.0]), params=np.array([2.0, 0.5]))
    assert v[0, 0] == pytest.approx(2 * math.sin(1.0) + 0.5, rel=1e-15)


atoms = st.sampled_from(["t", "pi", "2.5", "0.3", "e", "1"])


def exprs(depth):
    if depth == 0:
        return atoms
    sub = exprs(depth - 1)
    return st.one_of(
        atoms,
        st.tuples(sub, st.sampled_from(["+", "-", "*"]), sub).map(
            lambda x: f"({x[0]} {x[1]} {x[2]})"),
        st.tuples(st.sampled_from(["sin", "cos", "tanh", "abs"]), sub).map(
            lambda x: f"{x[0]}({x[1]})"),
        sub.map(lambda s: f"-{s}"),
    )


@settings(max_examples=60, deadline=None)
@given(exprs(3), st.floats(-5, 5))
def test_random_expressions_match_python(expr, t):
    ref = eval(expr, {"__builtins__": {}}, {**NS, "t": t})  # noqa: S307 (the independent reference)
    got = ev(expr, np.array([t]))[0]
    assert got == pytest.approx(ref, rel=1e-12, abs=1e-12)
