"""Time signals of a scenario: faults f_a, disturbance w (eqs. (54)-(55)), the known
nonlinearity f (Section 4: f = 5 sin(pi t)), and the channel vector g with F_i g = F_ai f_a +
B_wi w (Section 3.1).

Signals are written in scenario files as arithmetic expressions of ``t`` (seconds), of named
signals defined earlier, and of per-run parameters (``[randomize]``), piecewise in time.
Expressions are parsed with :mod:`ast` against a whitelist and compiled to a small postfix
program; nothing is ever passed to ``eval``. The same program is run by a numba interpreter
inside the simulation kernel and over time grids for plots and metrics, so what is simulated
is what is plotted.
"""

from __future__ import annotations

import ast
import difflib
import math
from dataclasses import dataclass, field

import numba
import numpy as np

from ..errors import ScenarioError

__all__ = ["Program", "SignalSet", "compile_signals", "eval_programs", "FUNCTIONS"]

# opcodes -------------------------------------------------------------------------------------
OP_CONST, OP_TIME, OP_PARAM, OP_ADD, OP_SUB, OP_MUL, OP_DIV, OP_POW, OP_NEG = range(9)
OP_FUNC1, OP_FUNC2, OP_LT, OP_SELECT = 9, 10, 11, 12

#: unary functions allowed in expressions (name -> id inside the interpreter)
FUNCTIONS = {
    "sin": 0, "cos": 1, "tan": 2, "exp": 3, "log": 4, "sqrt": 5, "abs": 6, "tanh": 7,
    "sign": 8, "step": 9, "atan": 10, "sinh": 11, "cosh": 12,
}
#: binary functions
FUNCTIONS2 = {"min": 0, "max": 1, "atan2": 2}
CONSTANTS = {"pi": math.pi, "e": math.e}
STACK = 64
#: limits on an expression: its text, the nesting of its syntax tree, and the length of
#: a compiled program (named signals are inlined where they are used, so a signal that
#: uses the previous one twice, 40 times over, would otherwise grow to 2^40 operations)
MAX_EXPR_CHARS = 2000
MAX_EXPR_DEPTH = 48
MAX_PROGRAM_OPS = 20000
MAX_PIECES = 256


@dataclass
class Program:
    """A compiled expression: postfix ``code`` (pairs opcode, argument) and constants."""

    code: list[int] = field(default_factory=list)
    consts: list[float] = field(default_factory=list)
    depth: int = 0  #: set by compile_signals from the code (_max_depth)

    def emit(self, op: int, arg: int = 0) -> None:
        self.code += [op, arg]


class _Compiler(ast.NodeVisitor):
    def __init__(self, where: str, text: str, signals: dict, params: list[str], prog: Program):
        self.where, self.text, self.signals = where, text, signals
        self.params, self.p = params, prog

    def fail(self, what: str) -> ScenarioError:
        return ScenarioError(f"{self.where}: {what} in expression {self.text!r}")

    def const(self, v: float):
        self.p.consts.append(float(v))
        self.p.emit(OP_CONST, len(self.p.consts) - 1)

    def visit_Expression(self, node):
        self.visit(node.body)

    def visit_Constant(self, node):
        if isinstance(node.value, bool) or not isinstance(node.value, (int, float)):
            raise self.fail(f"constant {node.value!r} is not a number")
        self.const(node.value)

    def visit_Name(self, node):
        n = node.id
        if n == "t":
            self.p.emit(OP_TIME)
        elif n in CONSTANTS:
            self.const(CONSTANTS[n])
        elif n in self.params:
            self.p.emit(OP_PARAM, self.params.index(n))
        elif n in self.signals:
            sub = self.signals[n]  # inline an earlier named signal
            size = (len(self.p.code) + len(sub.code)) // 2
            if size > MAX_PROGRAM_OPS:
                raise self.fail(f"using signal {n!r} here makes a program of {size} "
                                f"operations, more than the limit {MAX_PROGRAM_OPS} (named "
                                "signals are inlined where used); use each signal fewer times")
            off = len(self.p.consts)
            self.p.consts += sub.consts
            for k in range(0, len(sub.code), 2):
                op, arg = sub.code[k], sub.code[k + 1]
                self.p.emit(op, arg + off if op == OP_CONST else arg)
        else:
            known = ["t", *CONSTANTS, *self.params, *self.signals]
            near = difflib.get_close_matches(n, known, n=1)
            hint = f"; did you mean {near[0]!r}?" if near else f"; known names: {', '.join(known)}"
            raise self.fail(f"unknown name {n!r}{hint}")

    def visit_BinOp(self, node):
        ops = {ast.Add: OP_ADD, ast.Sub: OP_SUB, ast.Mult: OP_MUL, ast.Div: OP_DIV,
               ast.Pow: OP_POW}
        op = ops.get(type(node.op))
        if op is None:
            raise self.fail(f"operator {type(node.op).__name__} is not allowed")
        self.visit(node.left)
        self.visit(node.right)
        self.p.emit(op)

    def visit_UnaryOp(self, node):
        if isinstance(node.op, ast.USub):
            self.visit(node.operand)
            self.p.emit(OP_NEG)
        elif isinstance(node.op, ast.UAdd):
            self.visit(node.operand)
        else:
            raise self.fail(f"operator {type(node.op).__name__} is not allowed")

    def visit_Call(self, node):
        if not isinstance(node.func, ast.Name) or node.keywords:
            raise self.fail("only calls like sin(x) are allowed")
        name = node.func.id
        if name in FUNCTIONS and len(node.args) == 1:
            self.visit(node.args[0])
            self.p.emit(OP_FUNC1, FUNCTIONS[name])
        elif name in FUNCTIONS2 and len(node.args) == 2:
            self.visit(node.args[0])
            self.visit(node.args[1])
            self.p.emit(OP_FUNC2, FUNCTIONS2[name])
        else:
            allowed = ", ".join([*FUNCTIONS, *(f"{k}(a, b)" for k in FUNCTIONS2)])
            raise self.fail(f"function {name!r} with {len(node.args)} argument(s) is not "
                            f"allowed; allowed: {allowed}")

    def generic_visit(self, node):
        raise self.fail(f"{type(node).__name__} is not allowed (only numbers, t, names, "
                        "+ - * / **, and functions)")


def _compile_expr(text, where, signals, params, prog: Program | None = None) -> Program:
    if isinstance(text, (int, float)) and not isinstance(text, bool):
        text = repr(float(text))
    if not isinstance(text, str):
        raise ScenarioError(f"{where}: expected an expression string, got {_short(text)}")
    if len(text) > MAX_EXPR_CHARS:
        raise ScenarioError(f"{where}: expression of {len(text)} characters, more than the "
                            f"limit {MAX_EXPR_CHARS}; split it into named signals")
    try:
        tree = ast.parse(text, mode="eval")
    except SyntaxError as exc:
        raise ScenarioError(f"{where}: cannot parse expression {_short(text)} ({exc.msg})") \
            from None
    except (RecursionError, MemoryError):
        tree = None
    if tree is None or _ast_depth(tree) > MAX_EXPR_DEPTH:
        raise ScenarioError(f"{where}: expression nested deeper than {MAX_EXPR_DEPTH} levels "
                            f"(the limit) in {_short(text)}; split it into named signals")
    prog = prog or Program()
    _Compiler(where, text, signals, params, prog).visit(tree)
    return prog


def _short(x) -> str:
    r = repr(x)
    return r if len(r) <= 60 else r[:57] + "..."


def _ast_depth(tree) -> int:
    """Depth of a syntax tree (iterative; stops counting past MAX_EXPR_DEPTH)."""
    stack, deepest = [(tree, 1)], 0
    while stack:
        node, d = stack.pop()
        deepest = max(deepest, d)
        if deepest > MAX_EXPR_DEPTH:
            break
        stack.extend((c, d + 1) for c in ast.iter_child_nodes(node))
    return deepest


_PIECE_KEYS = ("until", "expr")


def _check_piece(pc, w: str):
    """A piece is a table of ``expr`` and (but for the last) ``until``, a finite time >= 0;
    returns its ``until`` as a float (None for the last)."""
    if not isinstance(pc, dict):
        raise ScenarioError(f"{w}: {_short(pc)} is not a table; give each piece as "
                            "{until = <s>, expr = \"...\"} (the last without until)")
    extra = [k for k in pc if k not in _PIECE_KEYS]
    if extra:
        near = difflib.get_close_matches(str(extra[0]), _PIECE_KEYS, n=1)
        raise ScenarioError(f"{w}: unknown key {extra[0]!r}"
                            + (f"; did you mean {near[0]!r}?" if near else "")
                            + "; a piece has only 'until' and 'expr'")
    if "expr" not in pc:
        raise ScenarioError(f"{w}.expr: missing; every piece needs an expression")
    until = pc.get("until")
    if until is None:
        return None
    if isinstance(until, bool) or not isinstance(until, (int, float)) \
            or not math.isfinite(until) or until < 0:
        raise ScenarioError(f"{w}.until: {_short(until)} is not a time; give a finite number "
                            "of seconds >= 0")
    return float(until)


def compile_piecewise(pieces, where, signals, params) -> Program:
    """Compile a signal: an expression, or a list of ``{until, expr}`` pieces.

    Piece k holds for ``until_{k-1} <= t < until_k``; the last piece has no ``until`` and holds
    to the end of the horizon. Encoded as nested selects, right-continuous at the breaks; an
    evaluation with ``left`` takes the piece ending at a break (the left limit there: what
    an integration step that ends on the break must see).
    """
    if not isinstance(pieces, list):
        return _compile_expr(pieces, where, signals, params)
    if not pieces:
        raise ScenarioError(f"{where}: empty list of pieces; give at least one {{expr = ...}}")
    if len(pieces) > MAX_PIECES:
        raise ScenarioError(f"{where}: {len(pieces)} pieces, more than the limit {MAX_PIECES}; "
                            "a signal of many breaks is a table, not a scenario")
    prog = Program()
    last = None
    for k, pc in enumerate(pieces):
        w = f"{where}[{k}]"
        until = _check_piece(pc, w)
        if k < len(pieces) - 1 and until is None:
            raise ScenarioError(f"{w}.until: missing; every piece but the last needs 'until'")
        if k == len(pieces) - 1 and until is not None:
            raise ScenarioError(f"{w}.until: the last piece must not have 'until' (it holds to "
                                "the end of the horizon); remove it or add a final piece")
        if until is not None:
            if last is not None and until <= last:
                raise ScenarioError(f"{w}.until: {until!r} is not after the previous break "
                                    f"{last!r}; breaks must increase")
            last = until
    # postfix: [e0, e1, ..., en-1], then for k from n-2 down to 0: select(t < u_k, e_k, rest)
    # Build as: cond_0 e_0 (cond_1 e_1 (... e_last) SELECT) SELECT
    def emit(k):
        pc = pieces[k]
        if k == len(pieces) - 1:
            _compile_expr(pc["expr"], f"{where}[{k}].expr", signals, params, prog)
            return
        prog.emit(OP_TIME)
        prog.consts.append(float(pc["until"]))
        prog.emit(OP_CONST, len(prog.consts) - 1)
        prog.emit(OP_LT)
        _compile_expr(pc["expr"], f"{where}[{k}].expr", signals, params, prog)
        emit(k + 1)
        prog.emit(OP_SELECT)

    emit(0)
    return prog


@dataclass
class SignalSet:
    """Compiled channel signals: vector programs packed for the numba interpreter.

    ``code``/``consts``/``starts`` hold all component programs of the channels in order;
    ``channels`` maps a channel name (``"g"``, ``"f"``) to its slice of components.
    """

    code: np.ndarray
    consts: np.ndarray
    starts: np.ndarray  # (n_programs + 1,) offsets into code (pairs)
    cstarts: np.ndarray  # (n_programs + 1,) offsets into consts
    channels: dict[str, slice]
    params: list[str]
    uses_params: bool

    def content(self) -> tuple:
        """Everything that fixes the signals' values: the packed programs and channel bounds
        (a cache key for tables of them)."""
        bounds = tuple((name, sl.start, sl.stop) for name, sl in sorted(self.channels.items()))
        return (self.code, self.consts, self.starts, self.cstarts, repr(bounds))

    def breaks(self) -> np.ndarray:
        """Sorted distinct times where a piece of some channel component ends (its
        ``until``): where a signal may jump. The engine splits integration steps there."""
        out = set()
        for j in range(len(self.starts) - 1):
            c = self.code[2 * self.starts[j]:2 * self.starts[j + 1]].reshape(-1, 2)
            for k in range(2, len(c)):
                if c[k, 0] == OP_LT and c[k - 1, 0] == OP_CONST and c[k - 2, 0] == OP_TIME:
                    out.add(float(self.consts[self.cstarts[j] + c[k - 1, 1]]))
        return np.array(sorted(out), dtype=float)

    def evaluate(self, channel: str, t, params=None, left: bool = False) -> np.ndarray:
        """Values of ``channel`` at times ``t``: array (len(t), dim); with ``left``, the left
        limits (the piece that ends at a break; elsewhere the same values).

        Identical component programs (e.g. the same signal on three axes) run once.
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        sl = self.channels[channel]
        prm = np.zeros(max(len(self.params), 1)) if params is None else np.asarray(params, float)
        out = np.empty((t.size, sl.stop - sl.start))
        uniq, copies = self._unique(channel)
        if len(uniq) == sl.stop - sl.start:
            # no duplicates: one call for the whole channel (the reference loop evaluates
            # single times tens of thousands of times; its cost is this call's overhead)
            eval_programs(self.code, self.consts, self.starts, self.cstarts, sl.start,
                          sl.stop, t, prm, out, bool(left))
            return out
        col = np.empty((t.size, 1))
        for j in uniq:
            eval_programs(self.code, self.consts, self.starts, self.cstarts, j, j + 1, t, prm,
                          col, bool(left))
            out[:, j - sl.start] = col[:, 0]
        for j, src in copies:
            out[:, j - sl.start] = out[:, src - sl.start]
        return out

    def _unique(self, channel: str) -> tuple[list[int], list[tuple[int, int]]]:
        """The channel's components whose programs are distinct (run once each), and
        (copy, original) pairs for the repeats; computed once per channel."""
        memo = self.__dict__.setdefault("_unique_memo", {})
        hit = memo.get(channel)
        if hit is None:
            sl = self.channels[channel]
            first: dict = {}
            uniq, copies = [], []
            for j in range(sl.start, sl.stop):
                key = (self.code[2 * self.starts[j]:2 * self.starts[j + 1]].tobytes(),
                       self.consts[self.cstarts[j]:self.cstarts[j + 1]].tobytes())
                if key in first:
                    copies.append((j, first[key]))
                else:
                    first[key] = j
                    uniq.append(j)
            hit = memo[channel] = (uniq, copies)
        return hit


def _max_depth(code: list[int]) -> int:
    """Largest stack depth a program reaches (checked against ``STACK`` before it runs)."""
    d = m = 0
    for k in range(0, len(code), 2):
        op = code[k]
        if op in (OP_CONST, OP_TIME, OP_PARAM):
            d += 1
        elif op == OP_SELECT:
            d -= 2
        elif op in (OP_ADD, OP_SUB, OP_MUL, OP_DIV, OP_POW, OP_LT, OP_FUNC2):
            d -= 1
        m = max(m, d)
    return m


def compile_signals(named: dict, channels: dict[str, list], params: list[str]) -> SignalSet:
    """Compile named scalar signals, then vector channels that may refer to them.

    Parameters
    ----------
    named : dict
        ``name -> expression or list of pieces``, in definition order (later ones may use
        earlier ones).
    channels : dict
        ``channel -> list of component expressions`` (e.g. ``g``, ``f``).
    params : list of str
        Names of per-run parameters usable in expressions.
    """
    reserved = {"t", *CONSTANTS, *FUNCTIONS, *FUNCTIONS2}
    compiled: dict[str, Program] = {}
    for name, body in named.items():
        if name in reserved or name in params:
            raise ScenarioError(f"signals.{name}: the name is reserved; choose another name")
        if not name.isidentifier():
            raise ScenarioError(f"signals.{name}: not a valid name; use letters, digits, _")
        compiled[name] = compile_piecewise(body, f"signals.{name}", compiled, params)
    progs: list[Program] = []
    slices = {}
    for ch, comps in channels.items():
        start = len(progs)
        for k, text in enumerate(comps):
            progs.append(compile_piecewise(text, f"channels.{ch}[{k}]", compiled, params))
        slices[ch] = slice(start, len(progs))
    for p in progs:
        if len(p.code) // 2 > MAX_PROGRAM_OPS:
            raise ScenarioError(f"a channel expression compiles to {len(p.code) // 2} "
                                f"operations, more than the limit {MAX_PROGRAM_OPS}; "
                                "simplify it")
        p.depth = _max_depth(p.code)
        if p.depth > STACK:
            raise ScenarioError(f"an expression is too deeply nested (depth {p.depth} > {STACK})")
    code = np.array([c for p in progs for c in p.code] or [0], dtype=np.int64)
    consts = np.array([c for p in progs for c in p.consts] or [0.0], dtype=np.float64)
    starts = np.cumsum([0] + [len(p.code) // 2 for p in progs]).astype(np.int64)
    cstarts = np.cumsum([0] + [len(p.consts) for p in progs]).astype(np.int64)
    uses = any(p.code[k] == OP_PARAM for p in progs for k in range(0, len(p.code), 2))
    return SignalSet(code, consts, starts, cstarts, slices, list(params), uses)


# ------------------------------------------------------------------------- interpreter
@numba.njit(cache=True, error_model="numpy")
def _func1(fid, a):
    if fid == 0:
        return math.sin(a)
    if fid == 1:
        return math.cos(a)
    if fid == 2:
        return math.tan(a)
    if fid == 3:
        return math.exp(a)
    if fid == 4:
        return math.log(a) if a > 0 else (-math.inf if a == 0 else math.nan)
    if fid == 5:
        return math.sqrt(a) if a >= 0 else math.nan
    if fid == 6:
        return abs(a)
    if fid == 7:
        return math.tanh(a)
    if fid == 8:
        return 1.0 if a > 0 else (-1.0 if a < 0 else 0.0)
    if fid == 9:
        return 1.0 if a >= 0 else 0.0
    if fid == 10:
        return math.atan(a)
    if fid == 11:
        return math.sinh(a)
    return math.cosh(a)


@numba.njit(cache=True, error_model="numpy")
def eval_program(code, consts, start, stop, cstart, t, params, stack, left=False):
    """Run one compiled program (pairs ``code[2*start:2*stop]``) at time ``t``.

    ``stack`` is caller-provided work space of length ``STACK`` (no allocation per call).
    ``left``: at a break ``t == until`` take the piece that ends there (the left limit).
    """
    sp = 0
    for k in range(start, stop):
        op = code[2 * k]
        arg = code[2 * k + 1]
        if op == OP_CONST:
            stack[sp] = consts[cstart + arg]
            sp += 1
        elif op == OP_TIME:
            stack[sp] = t
            sp += 1
        elif op == OP_PARAM:
            stack[sp] = params[arg]
            sp += 1
        elif op == OP_NEG:
            stack[sp - 1] = -stack[sp - 1]
        elif op == OP_FUNC1:
            stack[sp - 1] = _func1(arg, stack[sp - 1])
        elif op == OP_SELECT:
            b = stack[sp - 1]
            a = stack[sp - 2]
            c = stack[sp - 3]
            sp -= 2
            stack[sp - 1] = a if c != 0.0 else b
        else:
            b = stack[sp - 1]
            a = stack[sp - 2]
            sp -= 1
            if op == OP_ADD:
                r = a + b
            elif op == OP_SUB:
                r = a - b
            elif op == OP_MUL:
                r = a * b
            elif op == OP_DIV:
                r = a / b
            elif op == OP_POW:
                r = a**b
            elif op == OP_LT:  # only piece selection: t < until (t <= until for the left limit)
                r = 1.0 if (a < b) or (left and a == b) else 0.0
            else:  # OP_FUNC2
                if arg == 0:
                    r = min(a, b)
                elif arg == 1:
                    r = max(a, b)
                else:
                    r = math.atan2(a, b)
            stack[sp - 1] = r
    return stack[0]


@numba.njit(cache=True, error_model="numpy")
def eval_programs(code, consts, starts, cstarts, first, last, t, params, out, left=False):
    """Evaluate programs ``first..last-1`` at each time ``t[i]`` into ``out[i, :]``."""
    stack = np.empty(STACK)
    for i in range(t.size):
        for j in range(first, last):
            out[i, j - first] = eval_program(code, consts, starts[j], starts[j + 1],
                                             cstarts[j], t[i], params, stack, left)
