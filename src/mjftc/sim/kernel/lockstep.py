"""The fractional powers of a lane loop computed in lockstep (a speed measure: the same
operations on the same values, so the same bits).

A sliding-mode law takes several powers per axis (the NFTSM three: |z1|^gamma, |z2|^(p/q)
and (z2^2 + floor^2)^((1 - p/q) / 2)), each :func:`mjftc.sim.kernel.lanes._spow`: a log then
an exp, two chains of about a dozen dependent fused multiply-adds. Written one after
another, as the laws emit them, the nine powers of three axes reach the processor as nine
long chains in a row, and its reorder window (a few hundred instructions) holds only two or
three of them at a time: the law's loop waited on latency (docs/PERFORMANCE.md, fourteenth
session: 113 of the kernel's 206 cycles per lane-step). :func:`lockstep` rewrites each
straight-line lane loop of ``_block`` so that its independent powers are computed together,
statement by statement of :func:`~.lanes._slog` and :func:`~.lanes._sexp` interleaved across
the powers: each power's operations are exactly those of ``_spow``, in the same order, only
other powers' operations come between them, and IEEE arithmetic without fast-math flags
gives each the same result.

Which powers, and where (a loop body of plain statements only, as single_assign.py's):

- The statements a power depends on (the names it reads, through every statement before it
  that writes them, and memory: a subscript store or an unknown call orders everything
  around it) move up, in their order; then the powers that depend on no other power, in one
  group; then every other statement, in its order. A statement that moves up depends on no
  statement that stays below it, so each statement reads what it read before.
- A power that depends on another power stays a ``_spow`` call where it was.
- A loop with fewer than two such powers is left as it is, as is every loop when a
  statement shares its line with another (the edits are by line).

The lockstep code is written from the source of ``_slog`` and ``_sexp`` in lanes.py
(parsed here, their locals renamed per power and per assignment), so it cannot drift from
them; ``_spow`` must stay ``_sexp(a * _slog(x))``, checked on import. The bits are tested
against ``_spow`` (tests/test_lockstep.py) and in the kernel's outputs
(benchmarks/outputs_vs_commit.py).
"""

from __future__ import annotations

import ast
import builtins
import copy
import re
from pathlib import Path

from .single_assign import plain_loops

_LANES = Path(__file__).with_name("lanes.py")
#: calls that read no memory and write nothing: the rest order everything around them
_PURE = {"_spow", "abs", "min", "max", "float", "int", "_bits", "_from_bits", "_fma"}


def _functions() -> dict[str, ast.FunctionDef]:
    tree = ast.parse(_LANES.read_text())
    return {n.name: n for n in tree.body if isinstance(n, ast.FunctionDef)}


def _straight(fn: ast.FunctionDef) -> tuple[list[str], list[ast.stmt], ast.expr]:
    """(parameters, statements, returned expression) of a straight-line function."""
    body = list(fn.body)
    if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
        body = body[1:]  # the docstring
    *stmts, ret = body
    if not isinstance(ret, ast.Return) or not all(isinstance(s, ast.Assign) for s in stmts):
        raise RuntimeError(f"lanes.{fn.name} is no longer straight-line: lockstep.py "
                           "cannot interleave it")
    return [a.arg for a in fn.args.args], stmts, ret.value


def _power_program() -> list[tuple[str, ast.expr]]:
    """_spow(x, a) as a list of (local, expression) assignments, inputs ``x`` and ``a``,
    result ``_y``: _slog's body, ``_l`` = its value, _sexp's body on ``a * _l``."""
    fns = _functions()
    want = ast.dump(ast.parse("_sexp(a * _slog(x))", mode="eval").body)
    spow = fns["_spow"]
    ret = [s for s in spow.body if isinstance(s, ast.Return)]
    if [a.arg for a in spow.args.args] != ["x", "a"] or len(ret) != 1 \
            or ast.dump(ret[0].value) != want:
        raise RuntimeError("lanes._spow is no longer _sexp(a * _slog(x)): update lockstep.py")
    prog: list[tuple[str, ast.expr]] = []
    for name, arg, out, feed in (("_slog", "x", "_l", None), ("_sexp", "x", "_y", "_l")):
        params, stmts, value = _straight(fns[name])
        ren = {params[0]: arg if feed is None else "_e"}
        if feed is not None:
            prog.append(("_e", ast.parse(f"a * {feed}", mode="eval").body))
        for s in stmts:
            (t,) = s.targets
            prog.append((t.id, _rename(s.value, ren)))
        prog.append((out, _rename(value, ren)))
    return prog


def _helpers(prog) -> tuple[str, ...]:
    """The globals of lanes.py the program reads (imported by the kernel module): every name
    it loads that is neither one of its locals nor a builtin."""
    local = {"x", "a"} | {nm for nm, _ in prog}
    return tuple(sorted({n.id for _, e in prog for n in ast.walk(e) if isinstance(n, ast.Name)}
                        - local - set(dir(builtins))))


def _rename(node: ast.expr, ren: dict[str, str]) -> ast.expr:
    node = copy.deepcopy(node)
    for n in ast.walk(node):
        if isinstance(n, ast.Name) and n.id in ren:
            n.id = ren[n.id]
    return node


_PROGRAM = _power_program()
#: the helpers of lanes.py the lockstep code calls or reads
HELPERS = _helpers(_PROGRAM)


def group_lines(powers: list[tuple[str, str, str]], taken: set[str], tag: int) -> list[str]:
    """The lines computing ``target = _spow(x, a)`` for each (target, x, a) in lockstep."""
    def fresh(base: str) -> str:
        k = 0
        while True:
            name = f"_pw{tag}{base}_{k}"
            if name not in taken:
                taken.add(name)
                return name
            k += 1

    cur = [dict() for _ in powers]
    lines = []
    for i, (_, x, a) in enumerate(powers):
        for local, src in (("x", x), ("a", a)):
            cur[i][local] = fresh(f"{local}{i}")
            lines.append(f"{cur[i][local]} = {src}")
    for step, (local, expr) in enumerate(_PROGRAM):
        last = step == len(_PROGRAM) - 1
        for i, (target, _, _) in enumerate(powers):
            value = ast.unparse(_rename(expr, cur[i]))
            name = target if last else fresh(f"{local}{i}")
            lines.append(f"{name} = {value}")
            cur[i][local] = name
    return lines


def _reads_writes(s: ast.stmt) -> tuple[set[str], set[str], bool, bool]:
    """(names read, names written, reads memory, writes memory) of a plain statement; an
    unknown call counts as reading and writing memory."""
    reads, writes = set(), set()
    mread = mwrite = False
    for n in ast.walk(s):
        if isinstance(n, ast.Name):
            (writes if isinstance(n.ctx, ast.Store) else reads).add(n.id)
        elif isinstance(n, ast.Subscript):
            if isinstance(n.ctx, ast.Store):
                mwrite = True
            else:
                mread = True
        elif isinstance(n, ast.Attribute) and not (isinstance(n.value, ast.Name)
                                                   and n.value.id == "math"):
            mread = True
        elif isinstance(n, ast.Call):
            f = n.func
            pure = (isinstance(f, ast.Name) and f.id in _PURE) or (
                isinstance(f, ast.Attribute) and isinstance(f.value, ast.Name)
                and f.value.id == "math")
            if not pure:
                mread = mwrite = True
    if isinstance(s, ast.AugAssign) and isinstance(s.target, ast.Name):
        reads.add(s.target.id)
    return reads, writes, mread, mwrite


def _power(s: ast.stmt) -> tuple[str, ast.expr, ast.expr] | None:
    if (isinstance(s, ast.Assign) and len(s.targets) == 1
            and isinstance(s.targets[0], ast.Name) and isinstance(s.value, ast.Call)
            and isinstance(s.value.func, ast.Name) and s.value.func.id == "_spow"
            and len(s.value.args) == 2 and not s.value.keywords):
        return s.targets[0].id, s.value.args[0], s.value.args[1]
    return None


def _order(body: list[ast.stmt]) -> tuple[list[int], list[int], list[int]] | None:
    """(statements moved up, powers in the group, the rest), indices into ``body``; None
    when fewer than two powers can be grouped."""
    info = [_reads_writes(s) for s in body]
    preds: list[set[int]] = []
    for j, (rj, wj, mrj, mwj) in enumerate(info):
        pj = set()
        for i in range(j):
            ri, wi, mri, mwi = info[i]
            if (wi & rj) or (ri & wj) or (wi & wj) or (mwi and (mrj or mwj)) \
                    or (mri and mwj):
                pj.add(i)
        preds.append(pj)
    anc: list[set[int]] = []
    for j in range(len(body)):
        a = set(preds[j])
        for i in preds[j]:
            a |= anc[i]
        anc.append(a)
    powers = {j for j, s in enumerate(body) if _power(s)}
    group = sorted(p for p in powers if not anc[p] & powers)
    if len(group) < 2:
        return None
    up = set().union(*(anc[p] for p in group))
    placed = up | set(group)
    return sorted(up), group, [j for j in range(len(body)) if j not in placed]


def lockstep(src: str, func: str = "_block") -> str:
    """``src`` with the powers of each straight-line loop of ``func`` in lockstep (module
    docstring); ``src`` itself when there is nothing to group."""
    if src.count("_spow(") < 2:
        return src
    tree = ast.parse(src)
    fn = next((n for n in tree.body if isinstance(n, ast.FunctionDef)
               and n.name == func), None)
    if fn is None:
        return src
    # every identifier of the module (a superset of its names): the new names avoid them
    taken = set(re.findall(r"[A-Za-z_]\w*", src)) | set(dir(builtins))
    lines = src.splitlines(keepends=True)
    edits = []  # (first line, last line, new text), 1-based inclusive
    for tag, loop in enumerate(plain_loops(fn)):
        body = loop.body
        if sum(_power(s) is not None for s in body) < 2:
            continue  # nothing to group: no dependency analysis (a quadratic pass)
        spans = [(s.lineno, s.end_lineno) for s in body]
        if any(b[0] <= a[1] for a, b in zip(spans, spans[1:], strict=False)):
            continue  # two statements on one line
        order = _order(body)
        if order is None:
            continue
        up, group, rest = order
        # each statement's text: its lines and the comment lines above it
        text, start = [], loop.lineno + 1
        for s in body:
            text.append("".join(lines[start - 1:s.end_lineno]))
            start = s.end_lineno + 1
        indent = lines[body[0].lineno - 1][:body[0].col_offset]
        powers = []
        note = [f"{indent}# the powers below in lockstep (lockstep.py), each as "
                "_spow(x, a):\n"]
        for p in group:
            target, x, a = _power(body[p])
            powers.append((target, ast.unparse(x), ast.unparse(a)))
            note.append(f"{indent}#   {target} = _spow({powers[-1][1]}, {powers[-1][2]})\n")
        glines = note + [f"{indent}{ln}\n" for ln in group_lines(powers, taken, tag)]
        new = "".join(text[i] for i in up) + "".join(glines) + "".join(text[i] for i in rest)
        edits.append((loop.lineno + 1, body[-1].end_lineno, new))
    if not edits:
        return src
    for a, b, new in sorted(edits, reverse=True):
        lines[a - 1:b] = [new]
    # the helpers imported after the module's imports above every edit (lines that stand)
    first = min(a for a, _, _ in edits)
    last = max((n.end_lineno for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))
                and n.end_lineno < first), default=0)
    lines.insert(last, "from mjftc.sim.kernel.lanes import " + ", ".join(HELPERS)
                 + "  # the lockstep powers (lockstep.py)\n")
    return "".join(lines)
