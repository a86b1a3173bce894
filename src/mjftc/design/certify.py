"""Independent certificates of observer gains (numpy/scipy only, no SDP solver).

What is checked, for the linear augmented error eps = [e; e_g] of eq. (27) with constant g
and e_f = 0 (f is known in this project), eps' = M_i eps with M_i from
:func:`mjftc.estimation.adaptive.error_matrix` (K_i = Lambda T_i):

* per mode, the eigenvalues of A_i - L_i C_i and of M_i (information: a jump system can be
  mean-square stable with an unstable mode, and unstable with every mode stable);
* **mean-square stability, exactly** (NOTES item 10, Definition 1). The second moments
  X_i(t) = E[eps eps^T 1{r(t) = i}] obey the coupled Lyapunov ODEs

      X_i' = M_i X_i + X_i M_i^T + sum_j pi_ji X_j,                                   (*)

  which in column-major vec form is x' = A_ms x with

      A_ms = blockdiag(I kron M_i + M_i kron I) + Pi^T kron I_{d^2}.

  The error dynamics are mean-square (equivalently, for MJLS, stochastically) stable iff the
  spectral abscissa of A_ms is negative;
* when the gains carry the LMI variables Q_i (and O_i): the residual of the equality
  F_i^T Q_i = T_i C_i of Theorem 1 and the largest eigenvalue of Phi_i of eq. (42),
  recomputed here *independently of the LMI code* as the generator of the quadratic
  Lyapunov function V_i = e^T Q_i e + (1/zeta) e_g^T Lambda^{-1} e_g of eq. (43):

      Phi_i = P_i M_i + M_i^T P_i + sum_j pi_ij P_j + blockdiag(0, O_i / (zeta rho)),
      P_i = blockdiag(Q_i, Lambda^{-1} / zeta)

  (which equals the (e, e_g) block of (42) in the reading of :mod:`mjftc.design.lmi` exactly
  when the equality holds; the O_i term is the Young bound (45) of the g' input);
* with a sample time Ts, the spectral radius of each mode's sampled error map (what the
  flight computer runs, :func:`~mjftc.estimation.adaptive.sampled_error_matrix`) and the
  mean-square spectral radius of the sampled jump system with modes switching at samples.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field

import numpy as np
import scipy.linalg

from ..estimation.adaptive import error_matrix, sampled_error_matrix

__all__ = ["Certificate", "ModeCheck", "certify", "ms_operator", "ms_abscissa",
           "second_moments", "error_second_moments", "error_matrices"]

#: mean-square abscissa must be below -MS_MARGIN (1/s) for a certificate
MS_MARGIN = 1e-6
#: an unknown rate (1/s) a certificate with "?" entries must cover at least (beyond what a
#: 1 kHz flight computer could ever see between two samples)
UNKNOWN_RATE_MIN = 1e6
#: relative residual allowed in F_i^T Q_i = T_i C_i
EQ_RTOL = 1e-5


def ms_operator(M: np.ndarray, Pi: np.ndarray) -> np.ndarray:
    """Matrix of the coupled second-moment equations (*) in column-major vec form.

    Parameters
    ----------
    M : (N, d, d) per-mode matrices of eps' = M_i eps.
    Pi : (N, N) generator, row i = from mode i, rows sum to zero (eq. (16)).

    Returns
    -------
    (N d^2, N d^2) array; block (i, j) acts on vec X_j in the equation of X_i:
    ``I kron M_i + M_i kron I`` on the diagonal plus ``pi_ji I``.
    """
    M = np.asarray(M, float)
    Pi = np.asarray(Pi, float)
    N, d, _ = M.shape
    I = np.eye(d)
    A = np.kron(Pi.T, np.eye(d * d))
    for i in range(N):
        s = slice(i * d * d, (i + 1) * d * d)
        # vec(M X) = (I kron M) vec X, vec(X M^T) = (M kron I) vec X (column-major vec)
        A[s, s] += np.kron(I, M[i]) + np.kron(M[i], I)
    return A


def _sym_basis(d: int) -> np.ndarray:
    """Orthonormal basis (d^2, d(d+1)/2) of column-major vecs of symmetric d x d matrices."""
    cols = []
    for a in range(d):
        for b in range(a, d):
            E = np.zeros((d, d))
            if a == b:
                E[a, a] = 1.0
            else:
                E[a, b] = E[b, a] = 1.0 / np.sqrt(2.0)
            cols.append(E.reshape(-1, order="F"))
    return np.stack(cols, axis=1)


def _restrict_sym(A: np.ndarray, N: int, d: int) -> np.ndarray:
    """A restricted to the invariant subspace of symmetric X_i (exact, not an approximation).

    The operators here map PSD tuples to PSD tuples, so (Krein-Rutman) their dominant
    eigenvalue has a symmetric eigenvector; the restriction has the same abscissa/radius at
    (d(d+1)/(2 d^2))^3 ~ 1/6 of the cost of the full eigen-decomposition.
    """
    S = scipy.linalg.block_diag(*([_sym_basis(d)] * N))
    return S.T @ A @ S


def ms_abscissa(M: np.ndarray, Pi: np.ndarray) -> float:
    """Spectral abscissa (1/s) of :func:`ms_operator`; < 0 iff mean-square stable."""
    M = np.asarray(M, float)
    N, d = M.shape[0], M.shape[1]
    return float(np.max(np.linalg.eigvals(_restrict_sym(ms_operator(M, Pi), N, d)).real))


def second_moments(M: np.ndarray, Pi: np.ndarray, X0: np.ndarray, t,
                   *, per_mode: bool = False) -> np.ndarray:
    """Exact second moments of eps' = M_{r(t)} eps from the coupled equations (*).

    Parameters
    ----------
    M : (N, d, d) per-mode matrices.
    Pi : (N, N) generator (row i = from mode i).
    X0 : (N, d, d) initial X_i(0) = E[eps0 eps0^T 1{r(0) = i}]; for eps0 independent of the
        initial mode with distribution p0, ``X0[i] = p0[i] * E[eps0 eps0^T]``.
    t : (T,) times in seconds, >= 0 (any order; a uniform grid is propagated with one expm).
    per_mode : return X_i(t) per mode, (T, N, d, d), instead of the sum.

    Returns
    -------
    (T, d, d) array E[eps(t) eps(t)^T] (summed over modes), or (T, N, d, d) with per_mode.
    """
    M = np.asarray(M, float)
    N, d, _ = M.shape
    t = np.atleast_1d(np.asarray(t, float))
    X0 = np.asarray(X0, float)
    if X0.shape != (N, d, d):
        raise ValueError(f"X0 has shape {X0.shape}, expected {(N, d, d)}")
    A = ms_operator(M, Pi)
    x0 = np.concatenate([X0[i].reshape(-1, order="F") for i in range(N)])
    out = np.empty((t.size, N * d * d))
    dt = np.diff(t)
    if t.size > 1 and np.all(dt > 0) and np.allclose(dt, dt[0], rtol=1e-9, atol=0):
        E = scipy.linalg.expm(A * dt[0])
        x = scipy.linalg.expm(A * t[0]) @ x0
        for k in range(t.size):
            out[k] = x
            x = E @ x
    else:
        for k, tk in enumerate(t):
            out[k] = scipy.linalg.expm(A * tk) @ x0
    X = out.reshape(t.size, N, d * d).reshape(t.size, N, d, d, order="C")
    # undo column-major vec per block
    X = np.swapaxes(X, -1, -2)
    return X if per_mode else X.sum(axis=1)


def error_matrices(system, gains, zeta: float | None = None) -> np.ndarray:
    """(N, n+r, n+r) matrices M_i of the augmented error (27) with K_i = Lambda T_i."""
    z = gains.zeta if zeta is None else zeta
    K = np.einsum("ab,ibp->iap", gains.Lambda, gains.T)
    return error_matrix(system.A, system.C, system.F, gains.L, K, z)


def error_second_moments(system, gains, eps0_cov, p0, t) -> np.ndarray:
    """E[eps eps^T](t), (T, n+r, n+r), for E[eps0 eps0^T] = ``eps0_cov`` and initial mode
    distribution ``p0`` (independent of eps0). ``eps0_cov`` may also be a vector eps0."""
    d = system.n + system.r
    c = np.asarray(eps0_cov, float)
    if c.shape == (d,):
        c = np.outer(c, c)
    p0 = np.asarray(p0, float)
    X0 = p0[:, None, None] * c[None]
    return second_moments(error_matrices(system, gains), system.generator.Pi, X0, t)


@dataclass
class ModeCheck:
    """Per-mode numbers (mode is 1-based)."""

    mode: int
    acl_abscissa: float
    acl_eigs: list
    M_abscissa: float
    M_eigs: list
    sampled_radius: float | None = None
    phi_max_eig: float | None = None
    equality_residual: float | None = None


@dataclass
class Certificate:
    """Result of :func:`certify`; ``certified`` is the overall verdict."""

    certified: bool
    ms_abscissa: float
    ms_margin: float
    zeta: float
    modes: list[ModeCheck]
    Ts: float | None = None
    sampled_ms_radius: float | None = None
    failures: list[str] = field(default_factory=list)
    #: with partly unknown rates: max eigenvalue of Phi_i at each vertex of the rate term,
    #: and the total unknown rate (1/s) out of a mode up to which the certificate holds
    vertex_phi_max: list | None = None
    unknown_rate_bound: float | None = None

    def to_json(self) -> dict:
        def clean(o):
            if isinstance(o, dict):
                return {k: clean(v) for k, v in o.items()}
            if isinstance(o, (list, tuple)):
                return [clean(v) for v in o]
            if isinstance(o, complex):
                return [o.real, o.imag]
            if isinstance(o, (np.floating, np.integer)):
                return o.item()
            return o

        return clean(asdict(self))

    def dumps(self) -> str:
        return json.dumps(self.to_json(), indent=1)

    def table(self) -> str:
        def f(v):
            return "-" if v is None else f"{v:.4g}"

        lines = [f"{'mode':>4} {'max Re eig(A-LC)':>17} {'max Re eig(M)':>14} "
                 f"{'rho(sampled)':>13} {'max eig Phi':>12} {'|F^TQ-TC|rel':>13}"]
        for m in self.modes:
            lines.append(f"{m.mode:>4} {f(m.acl_abscissa):>17} {f(m.M_abscissa):>14} "
                         f"{f(m.sampled_radius):>13} {f(m.phi_max_eig):>12} "
                         f"{f(m.equality_residual):>13}")
        lines.append(f"mean-square abscissa of the error dynamics: {self.ms_abscissa:.6g} 1/s "
                     f"(certified needs < {-self.ms_margin:g})")
        if self.vertex_phi_max is not None:
            lines.append("unknown rates: max eig Phi over the vertices of the rate term "
                         f"{max(self.vertex_phi_max):.4g}; holds for every admissible completion"
                         f" with unknown rates out of a mode summing to < "
                         f"{self.unknown_rate_bound:.4g} 1/s (mean-square abscissa above: "
                         "the nominal completion)")
        if self.Ts is not None:
            lines.append(f"sampled (Ts = {self.Ts:g} s) mean-square spectral radius: "
                         f"{self.sampled_ms_radius:.8g}")
        lines.append("verdict: " + ("CERTIFIED" if self.certified else
                                    "NOT certified: " + "; ".join(self.failures)))
        return "\n".join(lines)


def _eigs(A) -> list:
    w = np.linalg.eigvals(A)
    w = w[np.argsort(-w.real)]
    return [complex(x) if abs(x.imag) > 0 else float(x.real) for x in w]


def sampled_ms_radius(Phi: np.ndarray, Pi: np.ndarray, Ts: float) -> float:
    """Mean-square spectral radius of eps_{k+1} = Phi_{r_k} eps_k, r_k the chain sampled at Ts.

    X_j(k+1) = sum_i p_ij Phi_i X_i Phi_i^T with P = expm(Pi Ts); stable iff < 1.
    """
    N, d, _ = Phi.shape
    P = scipy.linalg.expm(np.asarray(Pi, float) * Ts)
    Op = np.zeros((N * d * d, N * d * d))
    for i in range(N):
        Ki = np.kron(Phi[i], Phi[i])
        for j in range(N):
            Op[j * d * d:(j + 1) * d * d, i * d * d:(i + 1) * d * d] = P[i, j] * Ki
    return float(np.max(np.abs(np.linalg.eigvals(_restrict_sym(Op, N, d)))))


def _vertex_checks(system, gains, M, P, zeta, rho, rates, failures):
    """Phi_i at every vertex of the rate term and P_j - P_i <= 0 where pi_ii is unknown
    (docs/UNKNOWN_RATES.md), recomputed from the error matrices M_i; returns
    (max eigenvalue per vertex, the unknown-rate bound)."""
    from .lmi import rate_vertices

    n = system.n
    out, bound = [], float("inf")
    for i, (vlist, below) in enumerate(rate_vertices(system, rates)):
        base = P[i] @ M[i] + M[i].T @ P[i]
        if gains.O is not None:
            base[n:, n:] += gains.O[i] / (zeta * rho)
        worst = -np.inf
        for terms in vlist:
            Phi = base + sum((c * P[j] for c, j in terms), np.zeros_like(base))
            w = float(np.max(np.linalg.eigvalsh((Phi + Phi.T) / 2)))
            out.append(w)
            worst = max(worst, w)
            if w >= 0:
                failures.append(f"mode {i + 1}: Phi_{i + 1} is not negative definite at a "
                                f"vertex of the unknown rates (max eigenvalue {w:.3g})")
        for j in below:
            D = gains.Q[j] - gains.Q[i]
            up = float(np.max(np.linalg.eigvalsh((D + D.T) / 2)))
            if up > 0 and worst < 0:  # Phi + R (Q_j - Q_i) < 0 for R < -worst / up
                bound = min(bound, -worst / up)
    if bound < UNKNOWN_RATE_MIN:
        failures.append(f"P_j - P_i <= 0 (unknown pi_ii) holds only up to an unknown rate of "
                        f"{bound:.3g} 1/s (< {UNKNOWN_RATE_MIN:g})")
    return out, bound


def certify(system, gains, *, Ts: float | None = None, rho: float | None = None,
            rates=None) -> Certificate:
    """Check observer gains independently (module docstring).

    Parameters
    ----------
    system : MarkovJumpSystem
    gains : ObserverGains
        Shapes are checked (:class:`~mjftc.errors.GainsError` if they do not fit).
    Ts : float, optional
        Sample time (s) of the flight computer; adds the sampled-data checks.
    rho : float, optional
        The scalar rho of Lemma 2 / eq. (45) used with O_i in Phi_22; default
        ``gains.design["rho"]`` or 1.
    rates : PartialGenerator, optional
        Partly unknown rates: Phi_i is checked at every vertex of the rate term (so the
        certificate holds for every admissible completion; needs the gains' Q_i), and the
        mean-square abscissa is that of ``system.generator`` (one completion).

    Returns
    -------
    Certificate
        Certified iff the mean-square abscissa < -MS_MARGIN, and, where they apply, every
        Phi_i < 0, the equality residual <= EQ_RTOL, and the sampled mean-square radius < 1.
    """
    gains.check_fits(system)
    N, n = system.n_modes, system.n
    zeta = float(gains.zeta)
    Pi = system.generator.Pi
    M = error_matrices(system, gains)
    failures: list[str] = []
    modes: list[ModeCheck] = []
    Phis = None
    if Ts is not None:
        K = np.einsum("ab,ibp->iap", gains.Lambda, gains.T)
        Phis = sampled_error_matrix(system.A, system.B, system.C, system.F, gains.L, K, zeta, Ts)
    have_Q = gains.Q is not None and zeta > 0
    if rho is None:
        rho = float(gains.design.get("rho", 1.0)) if isinstance(gains.design, dict) else 1.0
    if have_Q:
        Laminv = np.linalg.inv(gains.Lambda)
        P = np.zeros((N, M.shape[1], M.shape[1]))
        for i in range(N):
            P[i, :n, :n] = gains.Q[i]
            P[i, n:, n:] = Laminv / zeta
    for i in range(N):
        Acl = system.A[i] - gains.L[i] @ system.C[i]
        ea, em = _eigs(Acl), _eigs(M[i])
        mc = ModeCheck(i + 1, float(np.max(np.real(ea))), ea, float(np.max(np.real(em))), em)
        if Phis is not None:
            mc.sampled_radius = float(np.max(np.abs(np.linalg.eigvals(Phis[i]))))
        if have_Q:
            Qi = gains.Q[i]
            lhs = system.F[i].T @ Qi
            res = np.linalg.norm(lhs - gains.T[i] @ system.C[i])
            mc.equality_residual = float(res / max(np.linalg.norm(lhs), 1e-300))
            if mc.equality_residual > EQ_RTOL:
                failures.append(f"mode {i + 1}: F^T Q = T C violated (relative residual "
                                f"{mc.equality_residual:.3g})")
            if np.min(np.linalg.eigvalsh((Qi + Qi.T) / 2)) <= 0:
                failures.append(f"mode {i + 1}: Q_{i + 1} is not positive definite")
            Phi = P[i] @ M[i] + M[i].T @ P[i] + np.einsum("j,jab->ab", Pi[i], P)
            if gains.O is not None:
                Phi[n:, n:] += gains.O[i] / (zeta * rho)
            mc.phi_max_eig = float(np.max(np.linalg.eigvalsh((Phi + Phi.T) / 2)))
            if mc.phi_max_eig >= 0:
                failures.append(f"mode {i + 1}: Phi_{i + 1} of eq. (42) is not negative "
                                f"definite (max eigenvalue {mc.phi_max_eig:.3g})")
        modes.append(mc)
    vphi = bound = None
    if rates is not None:
        if not have_Q:
            failures.append("unknown rates: the gains carry no Lyapunov matrices Q_i, so only "
                            "one completion of the generator can be checked; design them with "
                            "observer.design = \"lmi\" or \"lmi-mode-independent\"")
        else:
            vphi, bound = _vertex_checks(system, gains, M, P, zeta, rho, rates, failures)
    a = ms_abscissa(M, Pi)
    if not a < -MS_MARGIN:
        failures.append(f"mean-square abscissa {a:.4g} 1/s is not < {-MS_MARGIN:g}: the error "
                        "dynamics are not mean-square stable under the Markov chain")
    srad = None
    if Phis is not None:
        srad = sampled_ms_radius(Phis, Pi, Ts)
        if not srad < 1.0:
            failures.append(f"sampled error map (Ts = {Ts:g} s) has mean-square spectral radius "
                            f"{srad:.6g} >= 1; the gains are too fast for the sample rate")
    return Certificate(not failures, a, MS_MARGIN, zeta, modes, Ts, srad, failures, vphi,
                       bound)
