"""Adaptive observer (26) with the fast adaptive fault estimation law (28).

Continuous time, mode i known (Section 3.1), with e = x - xhat, e_g = g - ghat, e_y = C_i e:

    xhat' = A_i xhat + B_i (u + f) + F_i ghat + L_i (y - C_i xhat)                   (26)
    ghat' = Lambda T_i (e_y + zeta e_y')                                             (28)

The sign of (28) is "+" for this error convention (NOTES.md item 4); zeta = 0 gives the
conventional adaptive law of the paper's ref. [42].

Sampled data (what the kernel runs, :mod:`mjftc.sim.kernel`). The derivative in (28) is
never formed: (28) is exactly ghat = eta + zeta K e_y with eta' = K e_y (K = Lambda T_i), so
with L'_i = L_i + zeta F_i K_i the observer state z = [xhat; eta] obeys

    z' = Aa_i z + Ba_i (u + f) + G_i e_y,    Aa_i = [[A_i, F_i], [0, 0]],  Ba_i = [B_i; 0],
    G_i = [L'_i; K_i],   ghat = eta + zeta K_i e_y.

The flight computer propagates the model exactly over one period with u + f and the
innovation e_y,k held (ZOH):

    z_{k+1} = Phi_i z_k + Gu_i (u_k + f_k) + Ge_i e_y,k,    ghat_k = eta_k + zeta K_i e_y,k,

Phi_i = expm(Aa_i Ts), [Gu_i Ge_i] = int_0^Ts expm(Aa_i s) ds [Ba_i G_i]. Because the model
part is the plant's exact discretisation, zero error stays zero whatever the plant does
between samples (for g constant): the sampled error dynamics are autonomous,

    eps_{k+1} = (Phi_i - Ge_i [C_i 0]) eps_k,   eps = [e; g - eta],

a first-order-accurate image of the continuous design (eigenvalues exp(lambda Ts) + O(Ts^2)),
stable while Ts |lambda| is small. Holding y itself in (26) instead makes the error dynamics
depend on the state's motion between samples; in the paper scenario that bias in ghat,
fed back through the controller, drives the attitude to oscillate at about 2 rad.
This is NOTES.md item 5 ("the derivative term integrates exactly"), with the proportional
part zeta K e_y taken at the current sample; the literal recursion ghat_{k+1} = ghat_k +
K (Ts e_y,k + zeta (e_y,k - e_y,k-1)) delays that part by one sample, which with high
gains (||zeta K C F|| Ts of order 10, our first design) diverged within 10 ms.
For zeta = 0, eta = ghat and this is the conventional adaptive observer.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

__all__ = ["discretize_observer", "error_matrix", "observer_matrix", "sampled_error_matrix"]


def observer_matrix(A, C, F, L, K, zeta):
    """Continuous matrix of the error [e; g - eta] of the integrated form (one mode, 2-D).

    ``Ao = Aa - G [C 0]``; similar to :func:`error_matrix` (same eigenvalues).
    """
    n, r = A.shape[0], F.shape[1]
    Lp = L + zeta * F @ K
    Ao = np.zeros((n + r, n + r))
    Ao[:n, :n] = A - Lp @ C
    Ao[:n, n:] = F
    Ao[n:, :n] = -K @ C
    return Ao, Lp


def discretize_observer(A, B, C, F, L, K, zeta, Ts):
    """Phi_i (N, n+r, n+r), Gu_i (N, n+r, m), Ge_i (N, n+r, p) of the sampled observer."""
    N, n, _ = A.shape
    m, p, r = B.shape[2], C.shape[1], F.shape[2]
    nz = n + r
    Phi = np.empty((N, nz, nz))
    Gu = np.empty((N, nz, m))
    Ge = np.empty((N, nz, p))
    for i in range(N):
        Lp = L[i] + zeta * F[i] @ K[i]
        M = np.zeros((nz + m + p, nz + m + p))
        M[:n, :n] = A[i]
        M[:n, n:nz] = F[i]
        M[:n, nz:nz + m] = B[i]
        M[:n, nz + m:] = Lp
        M[n:nz, nz + m:] = K[i]
        E = scipy.linalg.expm(M * Ts)
        Phi[i] = E[:nz, :nz]
        Gu[i] = E[:nz, nz:nz + m]
        Ge[i] = E[:nz, nz + m:]
    return Phi, Gu, Ge


def sampled_error_matrix(A, B, C, F, L, K, zeta, Ts):
    """Per mode, the sampled error map Phi_i - Ge_i [C_i 0] (N, n+r, n+r)."""
    Phi, _, Ge = discretize_observer(A, B, C, F, L, K, zeta, Ts)
    N = A.shape[0]
    Ca = np.concatenate([C, np.zeros((N, C.shape[1], F.shape[2]))], axis=2)
    return Phi - Ge @ Ca


def error_matrix(A, C, F, L, K, zeta):
    """Matrix of the linear augmented error dynamics [e; e_g]' = M [e; e_g] for constant g.

    With e' = (A - LC) e + F e_g (eq. (27), e_f = 0) and e_g' = -ghat' = -K (C e + zeta C e')
    where K = Lambda T:

        M = [[ A - L C,                       F             ],
             [ -K C (I + zeta (A - L C)),    -zeta K C F    ]]

    Parameters are one mode's matrices (2-D) or stacks over modes (3-D); returns (.., n+r, n+r).
    """
    A, C, F, L, K = map(np.asarray, (A, C, F, L, K))
    if A.ndim == 3:
        return np.stack([error_matrix(A[i], C[i], F[i], L[i], K[i], zeta)
                         for i in range(A.shape[0])])
    n, r = A.shape[0], F.shape[1]
    Acl = A - L @ C
    M = np.zeros((n + r, n + r))
    M[:n, :n] = Acl
    M[:n, n:] = F
    M[n:, :n] = -K @ C @ (np.eye(n) + zeta * Acl)
    M[n:, n:] = -zeta * K @ C @ F
    return M
