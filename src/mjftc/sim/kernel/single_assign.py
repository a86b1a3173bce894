"""One name per assignment in the generated kernel's straight-line loops (a compile-time
measure: the same operations in the same order, so the same bits).

The generated code reuses short names: every lane loop loads ``x_0 = W[...]`` again, and a
sum is written ``s = 0.0; s = s + a; s = s + b``. numba rebuilds single assignment for each
name defined more than once, a pass over the whole function per name, which made its SSA
pass the largest of the kernel's compile (docs/PERFORMANCE.md). :func:`single_assignment`
renames such locals in the source, each assignment to a fresh name, where that cannot
change what any statement reads:

- only inside the body of a ``for`` loop made of plain statements (assignments and
  expressions, no ``if``, loop or ``with``), where the order of the statements is the order
  they run in;
- only a name that every such body assigns before it reads it, that no augmented or tuple
  assignment writes, and that appears nowhere else in the function (so no value flows into
  a body from outside it, from an earlier iteration, or out of it).

A renamed read refers to the latest assignment before it in its body, as in the original;
comments and layout are kept (the edits are by position).
"""

from __future__ import annotations

import ast
import builtins

_PLAIN = (ast.Assign, ast.AugAssign, ast.Expr, ast.Pass)


def plain_loops(fn: ast.FunctionDef) -> list[ast.For]:
    """The ``for`` loops of ``fn`` whose bodies are plain statements, in source order (found
    through the statements only: a walk of every expression node is most of the cost)."""
    out, todo = [], list(fn.body)
    while todo:
        n = todo.pop()
        if isinstance(n, ast.For) and not n.orelse \
                and all(isinstance(s, _PLAIN) for s in n.body):
            out.append(n)
        for fld in ("body", "orelse", "finalbody", "handlers", "cases"):
            todo.extend(x for x in getattr(n, fld, ()) if isinstance(x, ast.AST))
    return sorted(out, key=lambda n: n.lineno)


def _bodies(fn: ast.FunctionDef) -> list[list[ast.stmt]]:
    return [n.body for n in plain_loops(fn)]


def _unsafe(fn: ast.FunctionDef, bodies) -> set[str]:
    """Names that must keep their name (see the module's docstring)."""
    inside = {id(n) for body in bodies for s in body for n in ast.walk(s)}
    bad = {a.arg for a in fn.args.args + fn.args.kwonlyargs + fn.args.posonlyargs}
    bad |= set(dir(builtins))
    for n in ast.walk(fn):
        if isinstance(n, ast.Name) and id(n) not in inside:
            bad.add(n.id)
    for body in bodies:
        defined: set[str] = set()
        for s in body:
            direct = ({id(t) for t in s.targets if isinstance(t, ast.Name)}
                      if isinstance(s, ast.Assign) else set())
            for n in ast.walk(s):
                if not isinstance(n, ast.Name):
                    continue
                if isinstance(n.ctx, ast.Load):
                    if n.id not in defined:
                        bad.add(n.id)  # read before its assignment in this body
                elif id(n) not in direct:
                    bad.add(n.id)  # written by an augmented, tuple or named assignment
            if isinstance(s, ast.Assign):
                defined.update(t.id for t in s.targets if isinstance(t, ast.Name))
    return bad


def single_assignment(src: str, func: str = "_block") -> str:
    """``src`` with the locals of function ``func`` renamed as the module's docstring says
    (``src`` itself when it has no such function)."""
    tree = ast.parse(src)
    fn = next((n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)
               and n.name == func), None)
    if fn is None:
        return src
    bodies = _bodies(fn)
    bad = _unsafe(fn, bodies)
    taken = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)}
    edits: list[tuple[int, int, int, str]] = []  # (line, start col, end col, new name)
    serial = 0

    def fresh(name: str) -> str:
        nonlocal serial
        while True:
            serial += 1
            new = f"{name}__{serial}"
            if new not in taken:
                taken.add(new)
                return new

    def rename_reads(node, cur):
        for n in ast.walk(node):
            if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Load) and n.id in cur:
                edits.append((n.lineno, n.col_offset, n.end_col_offset, cur[n.id]))

    for body in bodies:
        cur: dict[str, str] = {}
        for s in body:
            if not isinstance(s, ast.Assign):  # reads only: an expression, an augmented
                rename_reads(s, cur)  # assignment (its target is never renamed)
                continue
            rename_reads(s.value, cur)
            for t in s.targets:
                if isinstance(t, ast.Name):
                    if t.id not in bad:
                        cur[t.id] = fresh(t.id)
                        edits.append((t.lineno, t.col_offset, t.end_col_offset, cur[t.id]))
                else:
                    rename_reads(t, cur)
    lines = src.splitlines(keepends=True)
    for ln, a, b, new in sorted(edits, reverse=True):
        line = lines[ln - 1]
        lines[ln - 1] = line[:a] + new + line[b:]
    return "".join(lines)
