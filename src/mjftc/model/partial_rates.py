"""Partly unknown transition rates: a generator some of whose entries are ``"?"``.

Row i of the generator (row i = from mode i, rows sum to zero, :mod:`mjftc.model.markov`)
splits into the known set K_i and the unknown set U_i (Zhang and Boukas, Automatica 45(2),
2009, continuous-time form). An *admissible completion* fills every ``"?"`` so that the
result is a generator. With lam_K^i = -sum_{j in K_i} pi_ij:

* i in K_i (diagonal known): the unknown off-diagonal rates are >= 0 and sum to lam_K^i,
  which must therefore be >= 0 (known off-diagonals cannot sum to more than |pi_ii|);
* i in U_i (diagonal unknown): the unknown off-diagonal rates are any numbers >= 0 and
  pi_ii = -sum_{j != i} pi_ij (|pi_ii| may be arbitrarily large).

The conditions a Lyapunov design must meet for every completion are in
:func:`PartialGenerator.vertices` (derivation: docs/UNKNOWN_RATES.md).
"""

from __future__ import annotations

import numpy as np

from ..errors import ScenarioError
from .markov import ROW_SUM_RTOL, Generator

__all__ = ["UNKNOWN", "PartialGenerator", "has_unknown", "first_unknown"]

#: the one string a generator entry may hold: "this rate is not known"
UNKNOWN = "?"


def has_unknown(entries) -> bool:
    return any(isinstance(v, str) for row in entries for v in row)


def first_unknown(entries) -> tuple[int, int] | None:
    """(row, column), 1-based, of the first ``"?"``, or None."""
    for i, row in enumerate(entries):
        for j, v in enumerate(row):
            if isinstance(v, str):
                return i + 1, j + 1
    return None


class PartialGenerator:
    """A generator with unknown entries (``"?"``), validated row by row.

    Parameters
    ----------
    entries : list of lists of float or ``"?"``, (N, N)
    field : str
        Scenario field for messages.

    Raises
    ------
    ScenarioError
        When the known entries of a row cannot belong to a generator: a negative known
        off-diagonal rate, a positive known diagonal, known off-diagonals summing to more
        than a known |pi_ii|, or a fully known row that does not sum to zero.
    """

    def __init__(self, entries, field: str = "markov.generator"):
        rows = [list(r) for r in entries]
        N = len(rows)
        if N == 0 or any(len(r) != N for r in rows):
            raise ScenarioError(f"{field}: must be a square N x N matrix; give one row per mode")
        for i, r in enumerate(rows):
            for j, v in enumerate(r):
                if isinstance(v, str) and v != UNKNOWN:
                    raise ScenarioError(f"{field}[{i + 1}][{j + 1}] = {v!r}: a rate is a number "
                                        f"or {UNKNOWN!r} (unknown)")
        self.known = np.array([[not isinstance(v, str) for v in r] for r in rows])
        self.values = np.array([[np.nan if isinstance(v, str) else float(v) for v in r]
                                for r in rows])
        self.n_modes, self.field = N, field
        V = self.values
        if not np.all(np.isfinite(V[self.known])):
            raise ScenarioError(f"{field}: entries must be finite; replace inf/nan entries")
        scale = max(float(np.max(np.abs(V[self.known]), initial=0.0)), 1e-300)
        for i in range(N):
            for j in range(N):
                if j != i and self.known[i, j] and V[i, j] < 0:
                    raise ScenarioError(f"{field}[{i + 1}][{j + 1}] = {float(V[i, j])!r}: a rate "
                                        f"from mode {i + 1} to mode {j + 1} must be >= 0 "
                                        f"(or {UNKNOWN!r})")
            off_known = [j for j in range(N) if j != i and self.known[i, j]]
            s_off = float(sum(V[i, j] for j in off_known))
            if self.known[i, i]:
                if V[i, i] > 0:
                    raise ScenarioError(f"{field}[{i + 1}][{i + 1}] = {float(V[i, i])!r}: a "
                                        "diagonal entry is minus the exit rate, so it must be "
                                        "<= 0")
                if len(off_known) == N - 1:
                    if abs(s_off + V[i, i]) > ROW_SUM_RTOL * scale:
                        raise ScenarioError(
                            f"{field}: row {i + 1} sums to {float(s_off + V[i, i])!r}, not 0; "
                            f"set the diagonal to {-s_off!r} or write {UNKNOWN!r} there")
                elif s_off > -V[i, i] * (1 + ROW_SUM_RTOL) + ROW_SUM_RTOL * scale:
                    raise ScenarioError(
                        f"{field}: row {i + 1}: the known rates out of mode {i + 1} sum to "
                        f"{s_off!r}, more than |pi_{i + 1}{i + 1}| = {float(-V[i, i])!r}, so no "
                        f"completion of the {UNKNOWN!r} entries is a generator; lower them, "
                        f"or raise |pi_{i + 1}{i + 1}| (or write {UNKNOWN!r} there)")

    # ------------------------------------------------------------------ structure
    @property
    def is_exact(self) -> bool:
        """True when every entry is known, or can be inferred from its row."""
        return all(self._row_kind(i) == "known" for i in range(self.n_modes))

    def unknown_off(self, i: int) -> list[int]:
        """0-based off-diagonal columns of row ``i`` that are unknown."""
        return [j for j in range(self.n_modes) if j != i and not self.known[i, j]]

    def _row_kind(self, i: int) -> str:
        """'known' (every entry known or inferred), 'diag-known', 'diag-unknown'."""
        if not self.unknown_off(i):
            return "known"
        return "diag-known" if self.known[i, i] else "diag-unknown"

    def lam_known(self, i: int) -> float:
        """lam_K^i = -sum_{j in K_i} pi_ij: the rate left for row i's unknown entries."""
        V = self.values[i]
        return float(max(-np.nansum(np.where(self.known[i], V, 0.0)), 0.0))

    def vertices(self, i: int):
        """Conditions for mode ``i`` (0-based) that hold for every admissible completion.

        Returns ``(terms, below)``: ``terms`` is a list of vertices, each a list of
        ``(coefficient, j)`` meaning the rate term sum_j coefficient P_j; the Lyapunov
        inequality He(P_i M_i) + [vertex] < 0 must hold at every vertex. ``below`` lists the
        modes j with the extra condition P_j - P_i <= 0 (diagonal unknown). Derivation:
        docs/UNKNOWN_RATES.md.
        """
        N, V = self.n_modes, self.values
        kind = self._row_kind(i)
        if kind == "known":
            row = self.exact_row(i)
            return [[(float(row[j]), j) for j in range(N)]], []
        K = [j for j in range(N) if self.known[i, j]]
        U = self.unknown_off(i)
        if kind == "diag-known":
            lam = self.lam_known(i)
            base = [(float(V[i, j]), j) for j in K]
            return [base + [(lam, l)] for l in U], []
        # diagonal unknown: sum_{j != i} pi_ij (P_j - P_i)
        offK = [j for j in K if j != i]
        terms = [(float(V[i, j]), j) for j in offK] + [(-float(sum(V[i, j] for j in offK)), i)]
        return [terms], U

    def exact_row(self, i: int) -> np.ndarray:
        """Row ``i`` of a 'known' row, the diagonal inferred when it was ``"?"``."""
        row = np.where(self.known[i], self.values[i], 0.0)
        row[i] = -(row.sum() - row[i])
        return row

    # ------------------------------------------------------------------ completions
    def nominal(self) -> Generator:
        """One admissible completion: row i's unknown off-diagonal rates share lam_K^i
        equally (diagonal known) or are 0 (diagonal unknown)."""
        N = self.n_modes
        P = np.zeros((N, N))
        for i in range(N):
            P[i] = np.where(self.known[i], self.values[i], 0.0)
            U = self.unknown_off(i)
            if U and self.known[i, i]:
                P[i, U] = self.lam_known(i) / len(U)
            P[i, i] = 0.0
            P[i, i] = -P[i].sum()
        return Generator(P, field=self.field)

    def sample(self, rng: np.random.Generator, max_rate: float = 1e4) -> Generator:
        """A random admissible completion: Dirichlet shares of lam_K^i (diagonal known);
        rates log-uniform on [1e-3, max_rate] or exactly 0 (diagonal unknown)."""
        N = self.n_modes
        P = np.zeros((N, N))
        for i in range(N):
            P[i] = np.where(self.known[i], self.values[i], 0.0)
            U = self.unknown_off(i)
            if U and self.known[i, i]:
                P[i, U] = self.lam_known(i) * rng.dirichlet(np.full(len(U), 0.5))
            elif U:
                w = np.exp(rng.uniform(np.log(1e-3), np.log(max_rate), size=len(U)))
                P[i, U] = np.where(rng.random(len(U)) < 0.2, 0.0, w)
            P[i, i] = 0.0
            P[i, i] = -P[i].sum()
        return Generator(P, field=self.field)

    def contains(self, Pi, rtol: float = 1e-9) -> bool:
        """True when generator ``Pi`` agrees with every known entry."""
        Pi = np.asarray(Pi, float)
        k = self.known
        return bool(np.allclose(Pi[k], self.values[k], rtol=rtol, atol=rtol))
