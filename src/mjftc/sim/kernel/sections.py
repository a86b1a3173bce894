"""The sections of the generated kernel: the work-array layout, the emitting helpers a
component's code is written with (:class:`Ctx`), and each hot section of one control step.

Every section is straight-line code for one :class:`~.codegen.Structure` in one loop over
the lanes. In the general kernel (the default) every matrix entry is read from the
lane-major copies ``ML``, so values are data and never change the code; a specialised
structure leaves its zero entries out and hoists the entries equal in every mode as
constants. Sums follow the order of the template's
generic loops (zero, then the terms in index order), so a lane computes the same bits in
either branch. The observer's sections come from the observer law
(:meth:`~mjftc.estimation.fafe.FAFEObserver.emit_correct`, ``emit_predict``), the control
law's from each controller law (:meth:`~mjftc.control.ControllerLaw.emit`); the plant's
RK4 (:func:`plant`) the plant kind's (:meth:`mjftc.model.plants.linear.LinearPlant.emit_step`
for the packaged kinds, all linear per mode).
"""

from __future__ import annotations

__all__ = ["MATS", "shape", "rows", "Ctx", "Emit", "hoist", "measure", "measure_flight",
           "control", "observer", "plant", "diverge"]

#: the per-mode matrices the kernel reads, in the order of their entry kinds
MATS = ("A", "B", "F", "C", "K", "Phi", "Gu", "Ge", "A21", "A22", "F2", "B2")


def shape(st, mat: str) -> tuple[int, int]:
    """(rows, columns) of matrix ``mat`` of :data:`MATS` for the dimensions of ``st``."""
    n, m, r, p, kk = st.n, st.m, st.r, st.p, st.kk
    nz = n + r
    return {"A": (n, n), "B": (n, m), "F": (n, r), "C": (p, n), "K": (r, p),
            "Phi": (nz, nz), "Gu": (nz, m), "Ge": (nz, p), "A21": (kk, kk), "A22": (kk, kk),
            "F2": (kk, r), "B2": (m, kk)}[mat]


def rows(st) -> tuple[dict, dict]:
    n, m, r, p, kk = st.n, st.m, st.r, st.p, st.kk
    nz = n + r
    w = {}
    o = 0
    for name, size in (("X", n), ("XH", n), ("ETAH", r), ("GH", r), ("EY", p), ("UF", m),
                       ("U", m), ("FK", m), ("GK", r), ("NXT", 1), ("TC", 1),
                       ("TE", 1), ("H", 1), ("BU", n), ("FRC", 3 * n), ("Z1", kk), ("Z1D", kk)):
        w[name] = o
        o += max(size, 0)
    if any(law.kernel_state for law in _law_classes(st)):
        w["CS"] = o  # the control law's state per axis (control/nftsm_st.py), zero at start
        o += kk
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


class Emit:
    """Lines of generated code with indentation."""

    def __init__(self):
        self.lines: list[str] = []

    def __call__(self, line: str, ind: int = 0):
        self.lines.append("    " * ind + line)

    def text(self, indent: str) -> str:
        return "\n".join(indent + ln if ln else ln for ln in self.lines) + "\n"


def _cols(st, mat: str) -> int:
    return shape(st, mat)[1]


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


class Ctx:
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


def _plant_law(st):
    from ...model.plants import PLANTS

    return PLANTS.get(st.plant)


def _law_classes(st):
    from ...control import CONTROLLERS

    return [CONTROLLERS.get(nm) for nm in st.laws]


def hoist(st, w, ml) -> Emit:
    e = Emit()
    for mat, arg in zip(MATS, ("A", "B", "F", "C", "K", "Phi", "Gu", "Ge", "A21", "A22", "F2",
                                "B2pinv"), strict=True):
        for i, row in enumerate(st.kind(mat)):
            for j, kd in enumerate(row):
                if kd == 1:
                    e(f"kc_{mat}_{i}_{j} = {arg}[0, {i}, {j}]")
    for a in range(st.kk):
        e(f"xd_{a} = xd[{a}]")
    return e


def measure(st, w, ml) -> Emit:
    """The observer's correction at the sample, then the control law's errors z1, z1'."""
    n, kk = st.n, st.kk
    ctx = Ctx(st, w, ml)
    e = Emit()
    e("for q in range(nl):")
    _load(e, 1, w, ("X", "x", n), ("XH", "xh", n))
    _observer_law(st).emit_correct(e, 1, ctx)
    for a in range(kk):
        e(f"z1_{a} = xh_{a} - xd_{a}", 1)
        e(f"z1d_{a} = xh_{kk + a}", 1)
        e(f"{_w(w, 'Z1', a)} = z1_{a}", 1)
        e(f"{_w(w, 'Z1D', a)} = z1d_{a}", 1)
    return e


def measure_flight(st, w, ml) -> tuple[Emit, Emit]:
    """A flight run's sample (template.py): y_k = C_i x(t_k) through the true mode's lane
    copy ``Ctl`` into ``ym`` (the sensors and the delay act on it there), then the
    observer's correction from what the computer got, ``ybuf[seen]``, with the believed
    mode's matrices, and the control law's errors z1, z1'."""
    n, p, kk = st.n, st.p, st.kk
    ctx = Ctx(st, w, ml)
    kC = st.kind("C")
    my = Emit()
    my("for q in range(nl):")
    _load(my, 1, w, ("X", "x", n))
    for a in range(p):
        terms = [None if kC[a][j] == 0 else
                 (f"kc_C_{a}_{j} * x_{j}" if kC[a][j] == 1 else f"Ctl[{a}, {j}, q] * x_{j}")
                 for j in range(n)]
        _sum(my, 1, "yv", "0.0", terms)
        my(f"ym[{a}, q] = yv", 1)
    corr = Emit()
    corr("for q in range(nl):")
    _load(corr, 1, w, ("XH", "xh", n))
    _observer_law(st).emit_correct_measured(corr, 1, ctx, lambda a: f"ybuf[seen, {a}, q]")
    for a in range(kk):
        corr(f"{_w(w, 'Z1', a)} = xh_{a} - xd_{a}", 1)
        corr(f"{_w(w, 'Z1D', a)} = xh_{kk + a}", 1)
    return my, corr


def control(st, w, ml) -> Emit:
    """One lane loop per distinct law code (the law is a run-time index into ``st.laws``:
    one compiled kernel serves every packaged law of a comparison). Each branch loads its
    law's per-axis values, then per axis the law sets ad_a, and the input follows by
    eqs. (34)-(35) (control/base.py)."""
    n, m, r, kk = st.n, st.m, st.r, st.kk
    groups: dict[str, list[int]] = {}
    for idx, law in enumerate(_law_classes(st)):
        groups.setdefault(law.code_id(), []).append(idx)
    e = Emit()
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
        if law.kernel_state:  # the law reads cs_a and leaves its next value there
            _load(e, 2, w, ("CS", "cs", kk))
        for a in range(kk):
            for ln in law.emit(a, lambda nm, a=a: f"v_{nm}_{a}"):
                e(ln, 2)
            if law.kernel_state:
                e(f"{_w(w, 'CS', a)} = cs_{a}", 2)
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


def observer(st, w, ml) -> Emit:
    e = Emit()
    _observer_law(st).emit_predict(e, Ctx(st, w, ml))
    return e


def plant(st, w, ml, part: str = "emit_step") -> Emit:
    """The plant's interval on the regular grid, from the plant kind's code (``part``:
    ``emit_step``; for an interval cut at a switch or a break, ``emit_bu`` and
    ``emit_segment``, the same arithmetic on each lane's own segment)."""
    e = Emit()
    getattr(_plant_law(st), part)(e, Ctx(st, w, ml))
    return e


def diverge(st, w) -> Emit:
    """okv[q]: every state of lane q finite and within the bound; nbad: lanes newly out
    (& rather than 'and', and the count by a comparison: no branch per element, so the loop
    vectorises)."""
    e = Emit()
    e("nbad = 0")
    e("for q in range(nl):")
    e("ok = True", 1)
    for i in range(st.n):
        e(f"ok = ok & (abs({_w(w, 'X', i)}) <= bound) & (abs({_w(w, 'XH', i)}) <= bound)", 1)
    for i in range(st.r):
        e(f"ok = ok & (abs({_w(w, 'ETAH', i)}) <= bound)", 1)
    e("okv[q] = ok", 1)
    # okv < alive: ok false on a live lane, as integers (a short-circuit `or` here was a
    # branch per lane that kept the loop scalar: 16 % of the PD kernel's cycles, 5 % after)
    e("nbad += 1 if okv[q] < alive[q] else 0", 1)
    return e
