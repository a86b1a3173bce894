"""Observer gains of eqs. (26) and (28): per mode L_i (n x p) and T_i (r x p), plus Lambda
(r x r, symmetric positive definite) and zeta >= 0 (zeta = 0 is the conventional adaptive law).

The JSON format (``mjftc-gains/1``), read by ``simulate`` and ``verify``, written by
``design``. Pure data: the files are read by :mod:`mjftc.scenario.gains_file` and written by
:mod:`mjftc.report.gains_file`::

    {"format": "mjftc-gains/1",
     "modes": [{"mode": 1, "L": [[...]], "T": [[...]], "Q": [[...]], "O": [[...]]}, ...],
     "Lambda": [[...]], "zeta": 1.0,
     "design": {"method": "...", ...}}

``Q``/``O`` (the LMI variables of Theorem 1) and ``design`` are optional.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import GainsError

__all__ = ["ObserverGains", "gains_from_json", "FORMAT"]

FORMAT = "mjftc-gains/1"


@dataclass(frozen=True)
class ObserverGains:
    """Gains of the adaptive observer (26) with the FAFE law (28).

    Attributes
    ----------
    L : numpy.ndarray, (N, n, p)
    T : numpy.ndarray, (N, r, p)
    Lambda : numpy.ndarray, (r, r)
    zeta : float
    Q, O : numpy.ndarray or None
        LMI variables of Theorem 1 when the gains came from it: (N, n, n) and (N, r, r).
    design : dict
        How the gains were made (method, solver, status, margins, ...).
    """

    L: np.ndarray
    T: np.ndarray
    Lambda: np.ndarray
    zeta: float
    Q: np.ndarray | None = None
    O: np.ndarray | None = None
    design: dict = field(default_factory=dict)

    def with_zeta(self, zeta: float) -> ObserverGains:
        """Same L_i, T_i, Lambda with another zeta (zeta = 0: the conventional law)."""
        return replace(self, zeta=float(zeta))

    def check_fits(self, system, where: str = "gains") -> None:
        """Raise :class:`GainsError` unless the shapes fit ``system`` (a MarkovJumpSystem)."""
        N, n, p, r = system.n_modes, system.n, system.p, system.r
        want = {"L": (N, n, p), "T": (N, r, p), "Lambda": (r, r)}
        for name, shape in want.items():
            got = getattr(self, name).shape
            if got != shape:
                raise GainsError(
                    f"{where}: {name} has shape {got}, the scenario needs {shape} "
                    f"({N} modes, n = {n} states, p = {p} outputs, r = {r} fault channels); "
                    "design gains for this scenario with 'mjftc design'")
        for name, shape in (("Q", (N, n, n)), ("O", (N, r, r))):
            M = getattr(self, name)
            if M is not None and M.shape != shape:
                raise GainsError(f"{where}: {name} has shape {M.shape}, expected {shape}")

    def to_json(self) -> dict:
        modes = []
        for i in range(self.L.shape[0]):
            d = {"mode": i + 1, "L": self.L[i].tolist(), "T": self.T[i].tolist()}
            if self.Q is not None:
                d["Q"] = self.Q[i].tolist()
            if self.O is not None:
                d["O"] = self.O[i].tolist()
            modes.append(d)
        return {"format": FORMAT, "modes": modes, "Lambda": self.Lambda.tolist(),
                "zeta": float(self.zeta), "design": self.design}


def _matrix(obj, where: str) -> np.ndarray:
    from ..components import FLOAT_LIMIT

    rows = obj if isinstance(obj, list) else [obj]
    for row in rows:
        for x in row if isinstance(row, list) else [row]:
            # JSON numbers only: numpy would read "1.5" and true as numbers
            if isinstance(x, bool) or not isinstance(x, (int, float)):
                raise GainsError(f"{where}: entry {str(x)[:40]!r} is not a number; give a list "
                                 "of rows of numbers")
            if abs(x) > FLOAT_LIMIT and math.isfinite(x):
                raise GainsError(f"{where}: entry {x!r} is beyond {FLOAT_LIMIT:g}; gains of "
                                 "that size are not a design")
    try:
        M = np.array(obj, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise GainsError(f"{where}: not a numeric matrix; give a list of rows of numbers") from None
    if M.ndim != 2:
        raise GainsError(f"{where}: expected a matrix (list of rows), got {M.ndim} dimension(s)")
    if not np.all(np.isfinite(M)):
        raise GainsError(f"{where}: non-finite entries (nan or inf); every entry must be finite")
    return M


def gains_from_json(data, where: str = "gains") -> ObserverGains:
    """Parse the JSON document of the gains format, validating every field."""
    if not isinstance(data, dict):
        raise GainsError(f"{where}: top level must be an object with 'modes', 'Lambda', 'zeta'")
    for key in ("modes", "Lambda", "zeta"):
        if key not in data:
            raise GainsError(f"{where}: missing key {key!r}; the format is {FORMAT} "
                             "(described in mjftc.estimation.gains)")
    modes = data["modes"]
    if not isinstance(modes, list) or not modes:
        raise GainsError(f"{where}.modes: must be a non-empty list, one entry per mode")
    Ls, Ts, Qs, Os = [], [], [], []
    for k, md in enumerate(modes):
        w = f"{where}.modes[{k}]"
        if not isinstance(md, dict) or "L" not in md or "T" not in md:
            raise GainsError(f"{w}: each mode needs 'L' and 'T' matrices")
        if md.get("mode", k + 1) != k + 1:
            raise GainsError(f"{w}.mode: {md.get('mode')!r}; list the modes 1, 2, ... in order")
        Ls.append(_matrix(md["L"], f"{w}.L"))
        Ts.append(_matrix(md["T"], f"{w}.T"))
        if "Q" in md:
            Qs.append(_matrix(md["Q"], f"{w}.Q"))
        if "O" in md:
            Os.append(_matrix(md["O"], f"{w}.O"))
    for name, lst in (("L", Ls), ("T", Ts), ("Q", Qs), ("O", Os)):
        if lst and len({m.shape for m in lst}) > 1:
            raise GainsError(f"{where}: {name} differs in shape between modes "
                             f"({sorted({m.shape for m in lst})}); all modes need one shape")
    for name, lst in (("Q", Qs), ("O", Os)):
        if lst and len(lst) != len(modes):
            raise GainsError(f"{where}: {name} given for some modes only; give it for all or none")
    Lam = _matrix(data["Lambda"], f"{where}.Lambda")
    if Lam.shape[0] != Lam.shape[1] or not np.allclose(Lam, Lam.T, rtol=1e-9, atol=1e-12):
        raise GainsError(f"{where}.Lambda: must be a symmetric square matrix")
    if np.min(np.linalg.eigvalsh(Lam)) <= 0:
        raise GainsError(f"{where}.Lambda: must be positive definite (smallest eigenvalue "
                         f"{np.min(np.linalg.eigvalsh(Lam)):.3g}); eq. (28) needs Lambda > 0")
    zeta = data["zeta"]
    if isinstance(zeta, bool) or not isinstance(zeta, (int, float)) or not math.isfinite(zeta) \
            or zeta < 0:
        raise GainsError(f"{where}.zeta: {zeta!r}; must be a finite number >= 0")
    design = data.get("design", {})
    return ObserverGains(np.stack(Ls), np.stack(Ts), Lam, float(zeta),
                         np.stack(Qs) if Qs else None, np.stack(Os) if Os else None,
                         design if isinstance(design, dict) else {})
