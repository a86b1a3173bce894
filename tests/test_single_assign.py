"""The generated kernel's renaming (mjftc.sim.kernel.single_assign): the same program.

Checked three ways: random loop programs run by Python before and after give the same
results; the paper's kernel source is the same syntax tree once the suffixes are removed;
the names that must not be renamed are not."""

from __future__ import annotations

import ast
import builtins
import re

from hypothesis import given, settings
from hypothesis import strategies as hs

from mjftc.api import prepare
from mjftc.sim.engine import structure
from mjftc.sim.kernel.codegen import kernel_source
from mjftc.sim.kernel.single_assign import single_assignment

NAMES = ("a", "b", "c", "d", "e", "f")


def _expr(draw, known) -> str:
    """An expression of names mostly assigned earlier in the body (else any name)."""
    pool = list(known) + ["q", "1.5", "k"]
    if draw(hs.integers(0, 9)) == 0:
        pool += list(NAMES)
    terms = draw(hs.lists(hs.sampled_from(pool), min_size=1, max_size=3))
    ops = draw(hs.lists(hs.sampled_from(("+", "-", "*")), min_size=len(terms) - 1,
                        max_size=len(terms) - 1))
    out = terms[0]
    for op, t in zip(ops, terms[1:], strict=True):
        out = f"({out} {op} {t})"
    if draw(hs.booleans()):
        out = f"({out} if q > 1 else {draw(hs.sampled_from(pool))})"
    return out


@hs.composite
def programs(draw) -> str:
    """def _block(k): a few assignments, then loops of plain statements (assignments,
    augmented and chained ones, expression statements) reading mostly names assigned before
    them in the body, then a read of at most one name after the loops (it must keep its
    value). Against a copy of the renaming that skips the reads of expression statements,
    these examples find the difference at once."""
    lines = ["def _block(k):", "    out = []"]
    for nm in draw(hs.lists(hs.sampled_from(NAMES), max_size=2, unique=True)):
        lines.append(f"    {nm} = {draw(hs.integers(-3, 3))}.0")
    for _ in range(draw(hs.integers(1, 3))):
        lines.append("    for q in range(4):")
        known: list[str] = []
        for _ in range(draw(hs.integers(1, 10))):
            kind = draw(hs.sampled_from(("assign", "assign", "assign", "aug", "store", "store",
                                         "two")))
            nm = draw(hs.sampled_from(NAMES))
            e = _expr(draw, known)
            if kind == "assign":
                lines.append(f"        {nm} = {e}")
            elif kind == "aug":
                lines.append(f"        {nm} += {e}")
            elif kind == "two":
                lines.append(f"        {nm} = {draw(hs.sampled_from(NAMES))} = {e}")
            else:
                lines.append(f"        out.append({e})")
            if kind in ("assign", "two"):
                known.append(nm)
    tail = draw(hs.lists(hs.sampled_from(NAMES), max_size=1))
    lines.append(f"    return out, [{', '.join(tail)}]")
    return "\n".join(lines) + "\n"


def _run(src: str):
    env: dict = {}
    try:
        exec(compile(src, "<p>", "exec"), env)  # noqa: S102 - the test's own programs
        return env["_block"](2.0)
    except (NameError, UnboundLocalError) as exc:  # a name read before any assignment
        return type(exc).__name__


@settings(max_examples=400, deadline=None)
@given(programs())
def test_random_loop_programs_compute_the_same(src):
    assert _run(single_assignment(src)) == _run(src)


def _strip(tree: ast.AST) -> str:
    for n in ast.walk(tree):
        if isinstance(n, ast.Name):
            n.id = re.sub(r"__\d+$", "", n.id)
    return ast.dump(tree)


def test_the_paper_kernel_is_the_same_tree_with_one_name_per_assignment():
    _, pb = prepare("paper")
    src = kernel_source(structure(pb, specialize=False)[0])
    out = single_assignment(src)
    assert _strip(ast.parse(out)) == _strip(ast.parse(src))
    assert src.count("#") == out.count("#")  # comments kept
    fn = next(n for n in ast.walk(ast.parse(out))
              if isinstance(n, ast.FunctionDef) and n.name == "_block")
    defs: dict[str, int] = {}
    for n in ast.walk(fn):
        if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Store):
            defs[n.id] = defs.get(n.id, 0) + 1
    before: dict[str, int] = {}
    for n in ast.walk(ast.parse(src)):
        if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Store):
            before[n.id] = before.get(n.id, 0) + 1
    # the sums and the lane loops' loads were the names defined again and again
    assert before["sa"] > 100 and before["x_0"] > 3 and before["s_0"] > 10
    assert "sa" not in defs and "x_0" not in defs and "s_0" not in defs
    renamed = sum(1 for k in defs if re.search(r"__\d+$", k))
    assert renamed > 1000
    # and every name the block reads is one it assigns, a parameter or a module's name
    # (a read left with its old name while its assignments were renamed would not be)
    tree = ast.parse(out)
    module = {t.id for n in tree.body if isinstance(n, ast.Assign) for t in n.targets
              if isinstance(t, ast.Name)}
    module |= {a.asname or a.name.split(".")[0] for n in tree.body
               if isinstance(n, (ast.Import, ast.ImportFrom)) for a in n.names}
    module |= {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
    params = {a.arg for a in fn.args.args}
    reads = {n.id for n in ast.walk(fn) if isinstance(n, ast.Name)
             and isinstance(n.ctx, ast.Load)}
    assert reads - set(defs) - params - module - set(dir(builtins)) == set()


def test_names_read_before_assignment_or_used_outside_keep_their_name():
    src = (
        "def _block(k):\n"
        "    t = 0.0\n"
        "    acc = 0.0\n"
        "    for q in range(3):\n"
        "        acc = acc + q  # carried from the previous iteration\n"
        "        t = q * k\n"
        "        u = t + 1.0\n"
        "        u = u * 2.0\n"
        "        w = u\n"
        "    for q in range(2):\n"
        "        w = q\n"
        "        n = w + 1\n"
        "        n += 1\n"
        "    return acc, t\n"
    )
    out = single_assignment(src)
    assert "acc = acc + q" in out  # read before its assignment in the body
    assert "        t = q * k" in out  # used outside the loops
    assert "        n = w__" in out and "n += 1" in out  # augmented somewhere: kept
    assert re.search(r"u__\d+ = t \+ 1\.0", out) and re.search(r"u__\d+ = u__\d+ \* 2\.0", out)
    assert _run(out) == _run(src)
    assert single_assignment("def other():\n    x = 1\n") == "def other():\n    x = 1\n"
