"""Quadrotor attitude plant of Section 2.1, eqs. (12)-(13), with the fault modes of Section 4.

x = [phi, theta, psi, p, q, r]; A = [[0, I3], [0, 0]]; B_i = [0; J^-1 diag(eff_i)]. The
paper does not print B_1..B_4 (NOTES.md item 1); the default effectiveness per mode is ours.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["QDRONE", "QuadrotorParams", "attitude_matrices", "DEFAULT_EFFECTIVENESS"]


@dataclass(frozen=True)
class QuadrotorParams:
    """Physical parameters; each with its unit and its source."""

    mass: float  #: kg, Table 1 (Qdrone, the paper's ref. [41])
    gravity: float  #: m/s^2, Table 1
    Ix: float  #: kg m^2, Table 1
    Iy: float  #: kg m^2, Table 1
    Iz: float  #: kg m^2, Table 1


#: Table 1 of the paper
QDRONE = QuadrotorParams(mass=1.121, gravity=9.80, Ix=0.010, Iy=0.008, Iz=0.015)

#: per-mode actuator effectiveness on (roll, pitch, yaw) torque: mode 1 healthy, 2 roll loss,
#: 3 pitch loss, 4 both (Section 4's text; the factor 0.5 is our choice, NOTES.md item 1)
DEFAULT_EFFECTIVENESS = ((1.0, 1.0, 1.0), (0.5, 1.0, 1.0), (1.0, 0.5, 1.0), (0.5, 0.5, 1.0))

STATE_NAMES = ("phi", "theta", "psi", "p", "q", "r")
STATE_UNITS = ("rad", "rad", "rad", "rad/s", "rad/s", "rad/s")


def attitude_matrices(params: QuadrotorParams, effectiveness, measure: str):
    """A, B, C, F stacked over modes for eq. (13) with per-mode effectiveness.

    ``measure`` is ``"angles_and_rates"`` (C = I6, our default: gyros measure rates,
    NOTES.md item 3) or ``"angles"`` (C = [I3 0], as printed in the paper). F = B_1, the
    healthy input matrix: faults and disturbance are torque-level (NOTES.md item 2).
    """
    eff = np.asarray(effectiveness, dtype=float)
    N = eff.shape[0]
    Jinv = np.diag([1.0 / params.Ix, 1.0 / params.Iy, 1.0 / params.Iz])
    A = np.zeros((N, 6, 6))
    A[:, :3, 3:] = np.eye(3)
    B = np.zeros((N, 6, 3))
    for i in range(N):
        B[i, 3:] = Jinv @ np.diag(eff[i])
    C1 = np.eye(6) if measure == "angles_and_rates" else np.hstack([np.eye(3), np.zeros((3, 3))])
    C = np.repeat(C1[None], N, axis=0)
    F1 = np.zeros((6, 3))
    F1[3:] = Jinv
    F = np.repeat(F1[None], N, axis=0)
    return A, B, C, F
