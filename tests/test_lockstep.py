"""The kernel's powers in lockstep (sim/kernel/lockstep.py): the same bits as ``_spow`` one
after another, and every statement still reads what it read before.

The oracle is the loop as written, compiled by numba beside its lockstep rewrite (neither
cached: an edit of lanes.py must be seen), on inputs that include zero, denormals, huge
values, infinities and NaN, where the bits of exp(a log x) are the most fragile."""

from __future__ import annotations

import ast
import inspect
import textwrap

import numba
import numpy as np
import pytest

from mjftc.sim.kernel import lanes
from mjftc.sim.kernel import lockstep as ls

# a lane loop shaped like a law's: loads, a store and a load of the same buffer between the
# powers, a power of a power, an unknown call, then stores of everything
SRC = textwrap.dedent('''
    import math
    import numpy as np
    from mjftc.sim.kernel.lanes import _TINY, _spow


    def helper(v):
        return v + 1.0


    def f(X, A, out, buf):
        for q in range(X.shape[1]):
            x0 = X[0, q]
            x1 = X[1, q]
            x2 = X[2, q]
            buf[q] = x0 * 2.0
            y0 = _spow(abs(x0) + _TINY, A[0, q])  # |x0|^a0
            t = buf[q] + x1
            y1 = _spow(abs(t) + _TINY, A[1, q])
            y2 = _spow(y0 + 1.0, A[2, q])
            s = math.copysign(y1, x2) + y0
            y3 = _spow(x2 * x2, A[3, q])
            y4 = _spow(abs(x1), A[4, q])
            y5 = _spow(abs(x2) + 0.5, A[5, q])
            y6 = _spow(abs(x0 - x1), A[6, q])
            y7 = _spow(abs(x1 + x2) + _TINY, A[7, q])
            y8 = _spow(abs(s), A[8, q])
            y9 = _spow(abs(x0 * x2) + _TINY, A[9, q])
            out[0, q] = y0
            out[1, q] = y1
            out[2, q] = y2
            out[3, q] = y3
            out[4, q] = y4
            out[5, q] = y5
            out[6, q] = y6
            out[7, q] = y7
            out[8, q] = y8
            out[9, q] = y9
            out[10, q] = s
''')


def _compile(src: str):
    ns: dict = {}
    exec(compile(src, "<lockstep test>", "exec"), ns)
    ns["helper"] = numba.njit(ns["helper"])
    ns["f"] = numba.njit(ns["f"], error_model="numpy")  # not cached: see the module
    return ns["f"]


def _body():
    fn = next(n for n in ast.walk(ast.parse(SRC)) if isinstance(n, ast.FunctionDef)
              and n.name == "f")
    return next(n for n in ast.walk(fn) if isinstance(n, ast.For)).body


def test_the_group_is_every_power_of_no_other_power_and_what_they_read_moves_up():
    body = _body()
    up, group, rest = ls._order(body)
    names = [ast.unparse(s).split(" = ")[0] for s in body]
    assert [names[i] for i in group] == ["y0", "y1", "y3", "y4", "y5", "y6", "y7", "y9"]
    # t reads buf after the store to it: both move up with it, in their order
    assert [names[i] for i in up] == ["x0", "x1", "x2", "buf[q]", "t"]
    # y2 reads y0, and y8 reads s, which reads y1: they stay calls below the group
    assert "y2" in [names[i] for i in rest] and "y8" in [names[i] for i in rest]
    out = ls.lockstep(SRC, func="f")
    calls = [ln.strip() for ln in out.splitlines()
             if "= _spow(" in ln and not ln.strip().startswith("#")]
    assert [c.split(" = ")[0] for c in calls] == ["y2", "y8"]
    assert "#   y0 = _spow(abs(x0) + _TINY, A[0, q])" in out  # the group says what it is


def test_an_unknown_call_orders_what_is_around_it():
    # helper() may write A, which y0 reads before it and every later power after it: no
    # two powers are independent of each other across the call
    src = SRC.replace("t = buf[q] + x1", "t = helper(x1)")
    body = next(n for n in ast.walk(ast.parse(src)) if isinstance(n, ast.For)).body
    assert ls._order(body) is None
    assert ls.lockstep(src, func="f") == src
    # before the first power, the call moves up with what it reads, and the rest groups
    src = SRC.replace("buf[q] = x0 * 2.0\n", "buf[q] = x0 * 2.0\n        h = helper(x2)\n")
    body = next(n for n in ast.walk(ast.parse(src)) if isinstance(n, ast.For)).body
    up, group, _ = ls._order(body)
    assert [ast.unparse(body[i]).split(" = ")[0] for i in up] == \
        ["x0", "x1", "x2", "buf[q]", "h", "t"]
    assert len(group) == 8


def test_lockstep_powers_have_the_bits_of_spow_one_after_another():
    rng = np.random.default_rng(5)
    n = 4099  # a vector remainder too
    X = rng.normal(size=(3, n)) * 10.0 ** rng.uniform(-8, 8, size=(3, n))
    X[:, :12] = [[0.0, -0.0, 1.0, -1.0, 5e-324, 2.2e-308, 1e308, np.inf, -np.inf, np.nan,
                  1e-300, 1.0000000000000002]] * 3
    X[1] = np.roll(X[1], 3)
    A = rng.uniform(-3.0, 3.0, size=(10, n))
    A[:, :5] = [0.0, 1.0, 0.5, 2.0, -1.0]
    before, after = _compile(SRC), _compile(ls.lockstep(SRC, func="f"))
    outs = []
    for k in (before, after):
        out, buf = np.zeros((11, n)), np.zeros(n)
        with np.errstate(all="ignore"):
            k(X, A, out, buf)
        outs.append((out, buf))
    for a, b in zip(outs[0], outs[1], strict=True):
        assert np.array_equal(a.view(np.int64), b.view(np.int64))
    # and they are powers: against numpy where the inputs are ordinary
    y0 = outs[0][0][0]
    x = np.abs(X[0]) + 1e-300
    ok = np.isfinite(x) & (x > 1e-8) & (x < 1e8)  # |a log x| <= 56: within 8 ulp (1 + 56)
    assert ok.sum() > n // 2
    np.testing.assert_allclose(y0[ok], x[ok] ** A[0][ok], rtol=2e-13)


def test_loops_with_one_power_or_statements_sharing_a_line_are_left_alone():
    one = "from mjftc.sim.kernel.lanes import _spow\n\ndef f(X, out):\n" \
          "    for q in range(3):\n        out[q] = _spow(X[q], 0.5)\n" \
          "        y = _spow(out[q], 2.0)\n        out[q] = y\n"
    assert ls.lockstep(one, func="f") == one  # a store is not a power: one power only
    shared = SRC.replace("x1 = X[1, q]\n", "x1 = X[1, q]; z = 0.0\n")
    assert ls.lockstep(shared, func="f") == shared


def test_spow_must_stay_exp_of_a_times_log(monkeypatch, tmp_path):
    lanes = ls._LANES.read_text().replace("return _sexp(a * _slog(x))",
                                          "return _sexp(_slog(x) * a)")
    fake = tmp_path / "lanes.py"
    fake.write_text(lanes)
    monkeypatch.setattr(ls, "_LANES", fake)
    with pytest.raises(RuntimeError, match="_sexp\\(a \\* _slog\\(x\\)\\)"):
        ls._power_program()


@pytest.mark.parametrize("specialize", [True, False])
def test_the_paper_kernel_takes_the_nftsm_powers_of_all_three_axes_in_one_group(specialize):
    # what the speed of docs/PERFORMANCE.md (fourteenth session) rests on: an emitter
    # that stopped the grouping (a store between the axes, say) would lose it silently
    from mjftc.api import prepare
    from mjftc.sim.engine import structure

    src = structure(prepare("paper")[1], specialize=specialize)[0].source
    law = src[src.index("if law == 0 or law == 1:"):src.index("elif law == 2:")]
    code = [ln for ln in law.splitlines() if not ln.strip().startswith("#")]
    assert law.count("# the powers below in lockstep") == 1
    assert sum("= _spow(" in ln for ln in law.splitlines()) == 9  # the group's note
    assert not any("_spow(" in ln for ln in code)
    # each power's log and exp: the lines of lanes._slog and _sexp with a fused multiply-add
    per = sum("_fma(" in ln for f in (lanes._slog, lanes._sexp)
              for ln in inspect.getsource(f.py_func).splitlines())
    assert per > 20
    assert sum(ln.strip().startswith("_pw") and "_fma(" in ln for ln in code) == 9 * per
