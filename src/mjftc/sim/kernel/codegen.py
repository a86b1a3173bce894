"""The closed-loop kernel, written for the structure of a problem and compiled once per structure.

:mod:`mjftc.sim.kernel.template` is the kernel with its hot sections left out; this module
writes those sections for one :class:`Structure` (dimensions, the controller laws it
serves, and the kind of every matrix entry: zero in every mode, one value in every mode, or
mode-dependent), as straight-line code in one loop over the lanes, and compiles the result
with numba. The code of each section comes from its component: the observer's
(:meth:`mjftc.estimation.fafe.FAFEObserver.emit_correct`, ``emit_predict``), each controller
law's (:meth:`mjftc.control.ControllerLaw.emit`), the linear plant's RK4 (here). The source
goes to the kernel cache directory (``$MJFTC_KERNEL_CACHE``, default
``~/.cache/mjftc/kernels``), named by a hash of the source itself and of the helper kernels,
so numba caches its machine code beside it: each structure compiles once per machine, and
any change to any emitter names a new file. Gains, matrices and signals stay run-time
arguments: a new gain or plant value with the same zero pattern reuses the compiled kernel.

The generated sums follow the order of the generic loops of the template (zero, then the
terms in index order), so each lane computes the same bits in the fused and generic branches
(tested against the generic branch and against a run alone).
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import os
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .args import ARG_NAMES

__all__ = ["Structure", "kernel_for", "kernel_source", "kernel_cache_dir", "is_compiled"]

_MATS = ("A", "B", "F", "C", "K", "Phi", "Gu", "Ge", "A21", "A22", "F2", "B2")
_LOADED: dict = {}


def kernel_cache_dir() -> Path:
    d = os.environ.get("MJFTC_KERNEL_CACHE")
    return Path(d) if d else Path.home() / ".cache" / "mjftc" / "kernels"


@dataclass(frozen=True)
class Structure:
    """What the generated code depends on; everything else is a run-time argument."""

    n: int
    m: int
    r: int
    p: int
    kk: int
    nsig_f: int
    nsig_g: int
    kinds: tuple  # per matrix of _MATS: tuple of rows of entry kinds (0, 1, 2)
    laws: tuple = ()  # controller laws served, by name; the kernel's ``law`` indexes it
    observer: str = "fafe"  # the observer law whose code the kernel runs

    @classmethod
    def of(cls, *, n, m, r, p, kk, nsig_f, nsig_g, kinds, laws, observer="fafe") -> Structure:
        ks = tuple(tuple(tuple(int(v) for v in row) for row in np.asarray(k)) for k in kinds)
        return cls(int(n), int(m), int(r), int(p), int(kk), int(nsig_f), int(nsig_g), ks,
                   tuple(laws), str(observer))

    def kind(self, mat: str) -> tuple:
        return self.kinds[_MATS.index(mat)]

    @functools.cached_property
    def source(self) -> str:
        return kernel_source(self)

    @functools.cached_property
    def key(self) -> str:
        """Hash of the generated source, the helper kernels and numba's version: a change to
        any of them names new kernel files, so a stale compiled kernel is never loaded."""
        import numba

        h = hashlib.blake2b(digest_size=10)
        h.update(self.source.encode())
        h.update((Path(__file__).parent / "lanes.py").read_bytes())
        h.update(numba.__version__.encode())
        return h.hexdigest()


# ------------------------------------------------------------------------------ layout
def _rows(st: Structure) -> tuple[dict, dict]:
    n, m, r, p, kk = st.n, st.m, st.r, st.p, st.kk
    nz = n + r
    w = {}
    o = 0
    for name, size in (("X", n), ("XH", n), ("ETAH", r), ("GH", r), ("EY", p), ("UF", m),
                       ("U", m), ("FK", m), ("GK", r), ("ACC", 1), ("NXT", 1), ("TC", 1),
                       ("TE", 1), ("H", 1), ("BU", n), ("XS", nz), ("KST", 4 * n),
                       ("FRC", 3 * n), ("Z1", kk), ("Z1D", kk)):
        w[name] = o
        o += max(size, 0)
    w["NROWS"] = max(o, 1)
    ml = {}
    o = 0
    for name, size in (("A", n * n), ("B", n * m), ("F", n * r), ("C", p * n), ("K", r * p),
                       ("Phi", nz * nz), ("Gu", nz * m), ("Ge", nz * p), ("A21", kk * kk),
                       ("A22", kk * kk), ("F2", kk * r), ("B2", m * kk)):
        ml[name] = o
        o += size
    ml["NML"] = max(o, 1)
    return w, ml


class _Emit:
    """Lines of generated code with indentation."""

    def __init__(self):
        self.lines: list[str] = []

    def __call__(self, line: str, ind: int = 0):
        self.lines.append("    " * ind + line)

    def text(self, indent: str) -> str:
        return "\n".join(indent + ln if ln else ln for ln in self.lines) + "\n"


def _cols(st: Structure, mat: str) -> int:
    return len(st.kind(mat)[0]) if st.kind(mat) else 0


def _term(st, ml, mat, i, j, src):
    """' + M[i, j] * src' for one entry of kind 1 or 2 (None for a structural zero)."""
    kd = st.kind(mat)[i][j]
    if kd == 0:
        return None
    if kd == 1:
        return f"kc_{mat}_{i}_{j} * {src}"
    return f"ML[{ml[mat] + i * _cols(st, mat) + j} * L + q] * {src}"


def _sum(e, ind, var, first, terms):
    """var = first; var = var + term ... (the order of the generic loops)."""
    e(f"{var} = {first}", ind)
    for t in terms:
        if t is not None:
            e(f"{var} = {var} + {t}", ind)


def _w(w, row, off=0):
    return f"W[{w[row] + off} * L + q]"


def _load(e, ind, w, *rows):
    """var_j = W[row j] for each (row, var, count): a lane loop's inputs into registers."""
    for row, var, count in rows:
        for j in range(count):
            e(f"{var}_{j} = {_w(w, row, j)}", ind)


class _Ctx:
    """What a component's emitter needs: the structure and the helpers above, bound to
    this kernel's layout (``term``: one matrix entry times a value, None for a structural
    zero; ``sum``: a sum in the generic loops' order; ``w``: a work-array row of the lane;
    ``load``: rows into registers)."""

    def __init__(self, st, w, ml):
        self.st, self._w, self._ml = st, w, ml

    def term(self, mat, i, j, src):
        return _term(self.st, self._ml, mat, i, j, src)

    def sum(self, e, ind, var, first, terms):
        _sum(e, ind, var, first, terms)

    def w(self, row, off=0):
        return _w(self._w, row, off)

    def load(self, e, ind, *rows):
        _load(e, ind, self._w, *rows)


def _observer_law(st):
    from ...estimation.fafe import OBSERVERS

    return OBSERVERS.get(st.observer)


def _law_classes(st):
    from ...control import CONTROLLERS

    return [CONTROLLERS.get(nm) for nm in st.laws]


def _hoist(st, w, ml) -> str:
    e = _Emit()
    for mat, arg in zip(_MATS, ("A", "B", "F", "C", "K", "Phi", "Gu", "Ge", "A21", "A22", "F2",
                                "B2pinv"), strict=True):
        for i, row in enumerate(st.kind(mat)):
            for j, kd in enumerate(row):
                if kd == 1:
                    e(f"kc_{mat}_{i}_{j} = {arg}[0, {i}, {j}]")
    for a in range(st.kk):
        e(f"xd_{a} = xd[{a}]")
    return e


def _measure(st, w, ml) -> _Emit:
    """The observer's correction at the sample, then the control law's errors z1, z1'."""
    n, kk = st.n, st.kk
    ctx = _Ctx(st, w, ml)
    e = _Emit()
    e("for q in range(nl):")
    _load(e, 1, w, ("X", "x", n), ("XH", "xh", n))
    _observer_law(st).emit_correct(e, 1, ctx)
    for a in range(kk):
        e(f"z1_{a} = xh_{a} - xd_{a}", 1)
        e(f"z1d_{a} = xh_{kk + a}", 1)
        e(f"{_w(w, 'Z1', a)} = z1_{a}", 1)
        e(f"{_w(w, 'Z1D', a)} = z1d_{a}", 1)
    return e


def _control(st, w, ml) -> _Emit:
    """One lane loop per distinct law code (the law is a run-time index into ``st.laws``:
    one compiled kernel serves every packaged law of a comparison). Each branch loads its
    law's per-axis values, then per axis the law sets ad_a, and the input follows by
    eqs. (34)-(35) (control/base.py)."""
    n, m, r, kk = st.n, st.m, st.r, st.kk
    groups: dict[str, list[int]] = {}
    for idx, law in enumerate(_law_classes(st)):
        groups.setdefault(law.code_id(), []).append(idx)
    e = _Emit()
    for g, (_, idxs) in enumerate(groups.items()):
        law = _law_classes(st)[idxs[0]]
        cond = " or ".join(f"law == {i}" for i in idxs)
        e(("if " if g == 0 else "elif ") + cond + ":")
        for j, nm in enumerate(law.kernel_names):
            for a in range(kk):
                e(f"v_{nm}_{a} = cvals[{j}, {a}]", 1)
        e("for q in range(nl):", 1)
        _load(e, 2, w, ("XH", "xh", n), ("GH", "gh", r), ("FK", "fk", m), ("Z1", "z1", kk),
              ("Z1D", "z1d", kk))
        for a in range(kk):
            for ln in law.emit(a, lambda nm, a=a: f"v_{nm}_{a}"):
                e(ln, 2)
            terms = []
            for j in range(kk):
                terms.append(_term(st, ml, "A21", a, j, f"xh_{j}"))
                terms.append(_term(st, ml, "A22", a, j, f"xh_{kk + j}"))
            terms += [_term(st, ml, "F2", a, j, f"gh_{j}") for j in range(r)]
            _sum(e, 2, "sa", "0.0", terms)
            e(f"ad_{a} = ad_{a} - sa", 2)
        for c in range(m):
            _sum(e, 2, "su", f"-fk_{c}",
                 [_term(st, ml, "B2", c, a, f"ad_{a}") for a in range(kk)])
            e(f"{_w(w, 'U', c)} = su", 2)
            e(f"{_w(w, 'UF', c)} = su + fk_{c}", 2)
    return e


def _observer(st, w, ml) -> _Emit:
    e = _Emit()
    _observer_law(st).emit_predict(e, _Ctx(st, w, ml))
    return e


def _plant(st, w, ml) -> _Emit:
    """RK4 over the whole interval for every lane, the forcing from the signal table: one
    lane loop for B_i u, then one per RK4 sub-step."""
    n, m, r = st.n, st.m, st.r
    kB, kF = st.kind("B"), st.kind("F")
    e = _Emit()
    e("for q in range(nl):")
    _load(e, 1, w, ("U", "u", m))
    for i in range(n):
        _sum(e, 1, f"bu_{i}", "0.0", [_term(st, ml, "B", i, j, f"u_{j}") for j in range(m)])
        e(f"{_w(w, 'BU', i)} = bu_{i}", 1)
    e("for st in range(S):")
    # table values at the stage times, and the constant entries times them (the product
    # once, outside the lane loop, as the generic branch forms it)
    e("jt = 2 * S * k + 2 * st", 1)
    for sx in range(3):
        lt = "l" if sx == 2 else ""  # a sub-step's end: the left limits
        for c in range(st.nsig_f):
            if any(kB[i][c] for i in range(n)):
                e(f"tf_{sx}_{c} = tab_f{lt}[jt + {sx}, {c}]", 1)
        for c in range(st.nsig_g):
            if any(kF[i][c] for i in range(n)):
                e(f"tg_{sx}_{c} = tab_g{lt}[jt + {sx}, {c}]", 1)
        for i in range(n):
            for c in range(st.nsig_f):
                if kB[i][c] == 1:
                    e(f"pb_{sx}_{i}_{c} = kc_B_{i}_{c} * tf_{sx}_{c}", 1)
            for c in range(st.nsig_g):
                if kF[i][c] == 1:
                    e(f"pf_{sx}_{i}_{c} = kc_F_{i}_{c} * tg_{sx}_{c}", 1)
    e("for q in range(nl):", 1)
    e(f"hq = {_w(w, 'H')}", 2)
    _load(e, 2, w, ("X", "x", n), ("BU", "bu", n))
    forced = [any(kB[i][c] for c in range(st.nsig_f)) or any(kF[i][c] for c in range(st.nsig_g))
              for i in range(n)]
    for sx in range(3):
        for i in range(n):
            if not forced[i]:
                e(f"f{sx}_{i} = bu_{i} + 0.0", 2)
                continue
            terms = []
            for c in range(st.nsig_f):
                kd = kB[i][c]
                if kd == 1:
                    terms.append(f"pb_{sx}_{i}_{c}")
                elif kd == 2:
                    terms.append(f"ML[{ml['B'] + i * m + c} * L + q] * tf_{sx}_{c}")
            for c in range(st.nsig_g):
                kd = kF[i][c]
                if kd == 1:
                    terms.append(f"pf_{sx}_{i}_{c}")
                elif kd == 2:
                    terms.append(f"ML[{ml['F'] + i * r + c} * L + q] * tg_{sx}_{c}")
            _sum(e, 2, "sf_", "0.0", terms)
            e(f"f{sx}_{i} = bu_{i} + sf_", 2)
    src = [f"x_{j}" for j in range(n)]
    for stage, sx, cstep in ((1, 0, None), (2, 1, "0.5"), (3, 1, "0.5"), (4, 2, "1.0")):
        if cstep is not None:
            for i in range(n):
                e(f"xs_{i} = x_{i} + {cstep} * hq * rk{stage - 1}_{i}", 2)
            src = [f"xs_{j}" for j in range(n)]
        for i in range(n):
            _sum(e, 2, f"rk{stage}_{i}", f"f{sx}_{i}",
                 [_term(st, ml, "A", i, j, src[j]) for j in range(n)])
    for i in range(n):
        e(f"{_w(w, 'X', i)} = x_{i} + (hq / 6.0) * (rk1_{i} + 2.0 * rk2_{i} + 2.0 * rk3_{i} "
          f"+ rk4_{i})", 2)
    return e


def _diverge(st, w) -> _Emit:
    """okv[q]: every state of lane q finite and within the bound; nbad: lanes newly out
    (& rather than 'and': no branch per element, so the loop vectorises)."""
    e = _Emit()
    e("nbad = 0")
    e("for q in range(nl):")
    e("ok = True", 1)
    for i in range(st.n):
        e(f"ok = ok & (abs({_w(w, 'X', i)}) <= bound) & (abs({_w(w, 'XH', i)}) <= bound)", 1)
    for i in range(st.r):
        e(f"ok = ok & (abs({_w(w, 'ETAH', i)}) <= bound)", 1)
    e("okv[q] = ok", 1)
    e("nbad += 0 if ok or not alive[q] else 1", 1)
    return e


def kernel_source(st: Structure) -> str:
    """The complete source of the kernel module for structure ``st``."""
    w, ml = _rows(st)
    head = [f"# generated by mjftc.sim.kernel.codegen for {st!r}"]
    head += [f"O_{k} = {v}" for k, v in w.items() if k != "NROWS"] + [f"NROWS = {w['NROWS']}"]
    head += [f"M_{k.upper()} = {v}" for k, v in ml.items() if k != "NML"]
    head += [f"NML = {ml['NML']}"]
    blocks = {"HEADER": "\n".join(head) + "\n", "HOIST": _hoist(st, w, ml),
              "MEASURE": _measure(st, w, ml), "CONTROL": _control(st, w, ml),
              "OBSERVER": _observer(st, w, ml), "PLANT": _plant(st, w, ml),
              "DIVERGE": _diverge(st, w)}
    tmpl = (Path(__file__).parent / "template.py").read_text()
    params = _Emit()
    for k in range(0, len(ARG_NAMES), 8):
        params(", ".join(ARG_NAMES[k:k + 8]) + ",")
    blocks["PARAMS"] = params
    blocks["ARGS"] = params
    out = []
    for line in tmpl.splitlines(keepends=True):
        s = line.strip()
        if s.startswith("#@"):
            blk = blocks[s[2:]]
            indent = line[: len(line) - len(line.lstrip())]
            out.append(blk if isinstance(blk, str) else blk.text(indent))
        else:
            out.append(line)
    return "".join(out)


def _path(st: Structure) -> Path:
    return kernel_cache_dir() / f"mjftc_kernel_{st.key}.py"


def _fallback(path: Path) -> Path:
    """Where the kernel goes when the cache directory is not writable: a private directory
    of this user under the system's temporary directory."""
    return Path(tempfile.gettempdir()) / f"mjftc-kernels-{os.getuid()}" / path.name


def _write(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".kernel.", suffix=".py", dir=path.parent)
    with os.fdopen(fd, "w") as fh:
        fh.write(text)
    os.chmod(tmp, 0o644)
    os.replace(tmp, path)  # the same content from any racing process: atomic either way


def kernel_for(st: Structure):
    """The compiled kernel (numba dispatcher) for structure ``st``: written, imported and
    compiled on first use, from numba's cache afterwards."""
    key = st.key
    hit = _LOADED.get(key)
    if hit is not None:
        return hit
    path = _path(st)
    if not path.exists():
        try:
            _write(path, st.source)
        except OSError:  # an unwritable cache directory
            path = _fallback(path)
            if not path.exists():
                _write(path, st.source)
    name = f"mjftc_kernel_{key}"
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    _LOADED[key] = mod.run_kernel
    return mod.run_kernel


def is_compiled(st: Structure) -> bool:
    """Whether the kernel of ``st`` is loaded or in numba's disk cache (numba's private
    cache index; on any surprise, False: the caller only prints a note)."""
    try:
        if not (_path(st).exists() or _fallback(_path(st)).exists()):
            return False
        k = kernel_for(st)
        return bool(k.signatures) or bool(k._cache._cache_file._load_index())
    except Exception:
        return False
