"""The Markov jump nonlinear system of eqs. (14)-(17):

    x' = A_i x + B_i (u + f(t)) + F_i g(t),     y = C_i x,     i = r(t),

with F_i g = F_ai f_a + B_wi w (Section 3.1). Matrices are stacked over modes: ``A`` has shape
(N, n, n), ``B`` (N, n, m), ``C`` (N, p, n), ``F`` (N, n, r). Modes are 0..N-1 here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ScenarioError
from .markov import Generator

__all__ = ["MarkovJumpSystem", "SecondOrderForm"]


@dataclass(frozen=True)
class SecondOrderForm:
    """The split x = [x1; x2] with x1' = x2 that the sliding-mode controllers need (eq. (29)).

    ``A21, A22`` (N, k, k), ``B2`` (N, k, m), ``F2`` (N, k, r) are the lower blocks;
    ``B2pinv`` (N, m, k) a right inverse, ``B2 @ B2pinv = I`` (eq. (35)).
    """

    k: int
    A21: np.ndarray
    A22: np.ndarray
    B2: np.ndarray
    F2: np.ndarray
    B2pinv: np.ndarray


@dataclass(frozen=True)
class MarkovJumpSystem:
    """Per-mode matrices of eq. (17) and the mode generator.

    Parameters
    ----------
    A, B, C, F : numpy.ndarray
        Stacked per mode: (N, n, n), (N, n, m), (N, p, n), (N, n, r).
    generator : Generator
        The validated transition-rate matrix Pi (eq. (52)).
    state_names : tuple of str
        Names of the n states (used in files, tables and figures).
    state_units : tuple of str
        Unit of each state (e.g. ``"rad"``, ``"rad/s"``).
    input_names, input_units, fault_names, fault_units : tuple of str
        Names and units of the m inputs (columns of B) and the r fault channels (columns of
        F, the components of g); default u1.., g1.. without units.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    F: np.ndarray
    generator: Generator
    state_names: tuple[str, ...]
    state_units: tuple[str, ...]
    input_names: tuple[str, ...] = ()
    input_units: tuple[str, ...] = ()
    fault_names: tuple[str, ...] = ()
    fault_units: tuple[str, ...] = ()

    def __post_init__(self):
        # inputs and fault channels unnamed: u1.., g1.. without units
        for attr, count, stem in (("input", self.B.shape[-1], "u"),
                                  ("fault", self.F.shape[-1], "g")):
            names = getattr(self, f"{attr}_names") or tuple(f"{stem}{j + 1}" for j in range(count))
            units = getattr(self, f"{attr}_units") or ("",) * len(names)
            object.__setattr__(self, f"{attr}_names", tuple(names))
            object.__setattr__(self, f"{attr}_units", tuple(units))
        self._check()

    def _check(self):
        N = self.generator.n_modes
        A, B, C, F = self.A, self.B, self.C, self.F
        for name, M in (("A", A), ("B", B), ("C", C), ("F", F)):
            if M.ndim != 3 or M.shape[0] != N:
                raise ScenarioError(f"plant.{name}: expected one matrix per mode ({N} modes), "
                                    f"got an array of shape {M.shape}")
            if not np.all(np.isfinite(M)):
                raise ScenarioError(f"plant.{name}: entries must be finite")
        n = A.shape[1]
        checks = (("A", A.shape[1:], (n, n)), ("B", B.shape[1:2], (n,)),
                  ("C", C.shape[2:], (n,)), ("F", F.shape[1:2], (n,)))
        for name, got, want in checks:
            if tuple(got) != want:
                need = {"A": "n x n", "B": "n rows", "F": "n rows", "C": "n columns"}[name]
                shape = {"A": A, "B": B, "C": C, "F": F}[name].shape[1:]
                raise ScenarioError(f"plant.{name}: shape {shape} does not "
                                    f"fit n = {n} states; give per-mode {name} with {need}")
        for field, names, units, count, what in (
                ("states", self.state_names, self.state_units, n, "states"),
                ("inputs", self.input_names, self.input_units, B.shape[2], "inputs (columns of B)"),
                ("faults", self.fault_names, self.fault_units, F.shape[2],
                 "fault channels (columns of F)")):
            if len(names) != count:
                raise ScenarioError(f"plant.{field}: {len(names)} names for {count} {what}; "
                                    "give one name each")
            if len(units) != count:
                unit = {"states": "units", "inputs": "input_units", "faults": "fault_units"}[field]
                raise ScenarioError(f"plant.{unit}: {len(units)} units for {count} {what}; "
                                    "give one unit each")

    # sizes -------------------------------------------------------------------------------
    @property
    def n_modes(self) -> int:
        return self.generator.n_modes

    @property
    def n(self) -> int:
        return self.A.shape[1]

    @property
    def m(self) -> int:
        return self.B.shape[2]

    @property
    def p(self) -> int:
        return self.C.shape[1]

    @property
    def r(self) -> int:
        return self.F.shape[2]

    def second_order(self) -> SecondOrderForm:
        """Split into x1' = x2, x2' = A21 x1 + A22 x2 + B2 (u + f) + F2 g (eq. (29)).

        Raises
        ------
        ScenarioError
            When the system is not in that form, saying which block breaks it.
        """
        n = self.n
        if n % 2:
            raise ScenarioError(f"controller: needs the second-order form x = [x1; x2] with "
                                f"x1' = x2, but the system has an odd number of states ({n})")
        k = n // 2
        A, B, F = self.A, self.B, self.F
        tol = 1e-12
        for i in range(self.n_modes):
            if not (np.allclose(A[i, :k, :k], 0, atol=tol)
                    and np.allclose(A[i, :k, k:], np.eye(k), atol=tol)):
                raise ScenarioError(
                    f"controller: needs the second-order form x1' = x2, but in mode {i + 1} the "
                    "upper blocks of A are not [0 I]; use a system in that form or a controller "
                    "that does not need it")
            if not (np.allclose(B[i, :k], 0, atol=tol) and np.allclose(F[i, :k], 0, atol=tol)):
                raise ScenarioError(
                    f"controller: needs the second-order form, but in mode {i + 1} the input or "
                    "fault matrix acts on x1 (upper rows of B or F are not zero)")
        B2 = B[:, k:, :]
        B2pinv = np.stack([np.linalg.pinv(b) for b in B2])
        for i in range(self.n_modes):
            if np.linalg.matrix_rank(B2[i]) < k:
                raise ScenarioError(
                    f"controller: B_{i + 1} has rank {np.linalg.matrix_rank(B2[i])} < {k} in its "
                    "lower block, so B_i B_i^+ = I (eq. (35)) cannot hold; every axis needs an "
                    "input with nonzero effectiveness")
        return SecondOrderForm(k, A[:, k:, :k].copy(), A[:, k:, k:].copy(), B2.copy(),
                               F[:, k:, :].copy(), B2pinv)

