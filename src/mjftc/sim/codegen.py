"""The closed-loop kernel, written for the structure of a problem and compiled once per structure.

:mod:`mjftc.sim.kernel_template` is the kernel with its hot sections left out; this module
writes those sections for one :class:`Structure` (dimensions, control law, RK4 sub-steps,
and the kind of every matrix entry: zero in every mode, one value in every mode, or
mode-dependent), as straight-line code in one loop over the lanes, and compiles the result
with numba. The source goes to the kernel cache directory (``$MJFTC_KERNEL_CACHE``, default
``~/.cache/mjftc/kernels``), named by a hash of the structure, the template and the helper
kernels, so numba caches its machine code beside it: each structure compiles once per
machine. Gains, matrices and signals stay run-time arguments: a new gain or plant value
with the same zero pattern reuses the compiled kernel.

The generated sums follow the order of the generic loops of the template (zero, then the
terms in index order), so each lane computes the same bits in the fused and generic branches
(tested against the generic branch and against a run alone).
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import os
import re
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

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

    @classmethod
    def of(cls, *, n, m, r, p, kk, nsig_f, nsig_g, kinds) -> Structure:
        ks = tuple(tuple(tuple(int(v) for v in row) for row in np.asarray(k)) for k in kinds)
        return cls(int(n), int(m), int(r), int(p), int(kk), int(nsig_f), int(nsig_g), ks)

    def kind(self, mat: str) -> tuple:
        return self.kinds[_MATS.index(mat)]

    @functools.cached_property
    def key(self) -> str:
        h = hashlib.blake2b(digest_size=10)
        h.update(repr(self).encode())
        h.update(_code_digest())
        return h.hexdigest()


_DIGEST: list = []


def _code_digest() -> bytes:
    """Of the code a generated kernel is made of (and numba's version): a change to any of
    them names new kernel files, so a stale compiled kernel is never loaded."""
    if not _DIGEST:
        import numba

        h = hashlib.blake2b(digest_size=16)
        for f in ("kernel_template.py", "kernel.py", "codegen.py"):
            h.update((Path(__file__).parent / f).read_bytes())
        h.update(numba.__version__.encode())
        _DIGEST.append(h.digest())
    return _DIGEST[0]


# ------------------------------------------------------------------------------ layout
def _rows(st: Structure) -> tuple[dict, dict]:
    n, m, r, p, kk = st.n, st.m, st.r, st.p, st.kk
    nz = n + r
    w = {}
    o = 0
    for name, size in (("X", n), ("XH", n), ("ETAH", r), ("GH", r), ("EY", p), ("UF", m),
                       ("U", m), ("FK", m), ("GK", r), ("ACC", 1), ("NXT", 1), ("TC", 1),
                       ("TE", 1), ("H", 1), ("BU", n), ("XS", nz), ("KST", 4 * n),
                       ("FRC", 3 * n), ("Z1", kk), ("Z1D", kk), ("Z2", kk)):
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
        e(f"k1i_{a} = k1inv[{a}]")
        e(f"k2_{a} = k2[{a}]")
        e(f"k2i_{a} = k2inv[{a}]")
        e(f"ki_{a} = k1i_{a} if law == LAW_NFTSM else 0.0")
    e("zfl2 = z2floor * z2floor")
    e("pw3 = 0.5 * (1.0 - pq)")
    return e


def _measure(st, w, ml) -> _Emit:
    n, r, p, kk = st.n, st.r, st.p, st.kk
    e = _Emit()
    e("for q in range(nl):")
    _load(e, 1, w, ("X", "x", n), ("XH", "xh", n))
    for j in range(n):
        e(f"d_{j} = x_{j} - xh_{j}", 1)
    for a in range(p):
        _sum(e, 1, f"ey_{a}", "0.0", [_term(st, ml, "C", a, j, f"d_{j}") for j in range(n)])
        e(f"{_w(w, 'EY', a)} = ey_{a}", 1)
    for i in range(r):
        _sum(e, 1, f"s_{i}", "0.0", [_term(st, ml, "K", i, j, f"ey_{j}") for j in range(p)])
        e(f"e_{i} = {_w(w, 'ETAH', i)}", 1)
        e(f"e_{i} = e_{i} - zeta * s_{i} if kz else e_{i}", 1)
        e(f"{_w(w, 'ETAH', i)} = e_{i}", 1)
        e(f"{_w(w, 'GH', i)} = e_{i} + zeta * s_{i}", 1)
    for a in range(kk):
        e(f"z1_{a} = xh_{a} - xd_{a}", 1)
        e(f"z1d_{a} = xh_{kk + a}", 1)
        e(f"z2_{a} = z1d_{a} + chi * z1_{a}", 1)
        e(f"{_w(w, 'Z1', a)} = z1_{a}", 1)
        e(f"{_w(w, 'Z1D', a)} = z1d_{a}", 1)
        e(f"{_w(w, 'Z2', a)} = z2_{a}", 1)
    return e


def _law(law: str, a: int) -> list[str]:
    """The desired acceleration of axis a, ``ad_a`` (control/laws.py; NOTES.md item 6)."""
    z1, z1d, z2 = f"z1_{a}", f"z1d_{a}", f"z2_{a}"
    if law == "pd":
        return [f"ad_{a} = -kp * {z1} - kd * {z1d}"]
    if law == "smc":
        return [f"sm = {z1d} + c_smc * {z1}",
                f"ad_{a} = (-c_smc * {z1d} - eps * sm - eta * min(1.0, max(-1.0, sm / phi)))"]
    ki = f"ki_{a}"  # 1/k1 for the NFTSM, 0 for the NTSM (hoisted)
    return [
        f"az1 = abs({z1})",
        f"az2 = abs({z2})",
        f"p1 = _spow(abs({z1}) + _TINY, gam)",  # |z1|^gamma
        f"p2 = _spow(abs({z2}) + _TINY, pq)",  # |z2|^(p/q)
        f"reg = _spow({z2} * {z2} + zfl2, pw3)",  # |z2|_d^(1-p/q), d = z2_floor
        f"sm = ({z1} + {ki} * math.copysign(p1, {z1}) + k2i_{a} * math.copysign(p2, {z2}))",
        # |z1|^(gamma-1) = |z1|^gamma / |z1|; |z2|^(2-p/q) = z2^2 / |z2|^(p/q)
        "pg1 = p1 / az1 if az1 > 1e-200 else 0.0",
        f"fast = 1.0 + gam * {ki} * pg1",
        "p22 = (az2 * az2) / p2 if az2 > 1e-200 else 0.0",
        f"core = math.copysign(p22, {z2}) - chi * {z1} * reg",
        f"vv = -(k2_{a} / pq) * (core * fast + reg * (eps * sm + eta * min(1.0, max(-1.0, "
        "sm / phi))))",
        f"ad_{a} = vv - chi * {z1d}",
    ]


def _control(st, w, ml) -> _Emit:
    """One lane loop per law (the law is a run-time argument: one compiled kernel serves
    the four laws of a comparison)."""
    n, m, r, kk = st.n, st.m, st.r, st.kk
    e = _Emit()
    for cond, law in (("if law == LAW_PD:", "pd"), ("elif law == LAW_SMC:", "smc"),
                      ("else:", "nftsm")):
        e(cond)
        e("for q in range(nl):", 1)
        _load(e, 2, w, ("XH", "xh", n), ("GH", "gh", r), ("FK", "fk", m), ("Z1", "z1", kk),
              ("Z1D", "z1d", kk), ("Z2", "z2", kk))
        for a in range(kk):
            for ln in _law(law, a):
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
    n, m, r, p = st.n, st.m, st.r, st.p
    e = _Emit()
    e("for q in range(nl):")
    _load(e, 1, w, ("XH", "xh", n), ("ETAH", "e", r), ("UF", "uf", m), ("EY", "ey", p))
    for i in range(n + r):
        terms = [_term(st, ml, "Phi", i, j, f"xh_{j}") for j in range(n)]
        terms += [_term(st, ml, "Phi", i, n + j, f"e_{j}") for j in range(r)]
        terms += [_term(st, ml, "Gu", i, j, f"uf_{j}") for j in range(m)]
        terms += [_term(st, ml, "Ge", i, j, f"ey_{j}") for j in range(p)]
        _sum(e, 1, f"z_{i}", "0.0", terms)
    for i in range(n):
        e(f"{_w(w, 'XH', i)} = z_{i}", 1)
    for i in range(r):
        e(f"{_w(w, 'ETAH', i)} = z_{n + i}", 1)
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
        for c in range(st.nsig_f):
            if any(kB[i][c] for i in range(n)):
                e(f"tf_{sx}_{c} = tab_f[jt + {sx}, {c}]", 1)
        for c in range(st.nsig_g):
            if any(kF[i][c] for i in range(n)):
                e(f"tg_{sx}_{c} = tab_g[jt + {sx}, {c}]", 1)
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
    head = [f"# generated by mjftc.sim.codegen for {st!r}"]
    head += [f"O_{k} = {v}" for k, v in w.items() if k != "NROWS"] + [f"NROWS = {w['NROWS']}"]
    head += [f"M_{k.upper()} = {v}" for k, v in ml.items() if k != "NML"]
    head += [f"NML = {ml['NML']}"]
    blocks = {"HEADER": "\n".join(head) + "\n", "HOIST": _hoist(st, w, ml),
              "MEASURE": _measure(st, w, ml), "CONTROL": _control(st, w, ml),
              "OBSERVER": _observer(st, w, ml), "PLANT": _plant(st, w, ml),
              "DIVERGE": _diverge(st, w)}
    tmpl = (Path(__file__).parent / "kernel_template.py").read_text()
    # _block takes run_kernel's arguments (written, and documented, once: run_kernel's)
    i = tmpl.index("def run_kernel(\n") + len("def run_kernel(\n")
    params = tmpl[i:tmpl.index("\n):\n", i) + 1]
    names = [a.strip() for a in re.sub(r"#[^\n]*", "", params).split(",") if a.strip()]
    args = _Emit()
    for k in range(0, len(names), 8):
        args(", ".join(names[k:k + 8]) + ",")
    blocks["PARAMS"] = params
    blocks["ARGS"] = args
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
            _write(path, kernel_source(st))
        except OSError:  # an unwritable cache directory
            path = _fallback(path)
            if not path.exists():
                _write(path, kernel_source(st))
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
