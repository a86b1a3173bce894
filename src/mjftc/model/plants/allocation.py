"""Control allocation of a four-rotor vehicle: the mixer and its inverse.

Rotor i at (x_i, y_i) in the body frame (x forward, y left, z up) with thrust t_i = k_F w_i^2
along +z_b and reaction torque s_i k_M w_i^2 about +z_b (s_i = +-1, its spin direction)
gives the wrench

    [T; tau_x; tau_y; tau_z] = M t,   M = [1 ... 1; y_i ...; -x_i ...; s_i k_M / k_F ...],

(r_i x t_i e_z = (y_i t_i, -x_i t_i, 0)). The allocator is M^-1 of the *healthy* vehicle: it
turns the total thrust m g and the torque u the flight computer asks for into thrusts, then
rotor speeds w_i = sqrt(t_i / k_F), clipped to [w_min, w_max]. It never learns the mode: a
weak rotor shows up in the flight computer's B_i (the design model, eq. (13)), not here.
"""

from __future__ import annotations

import numpy as np

__all__ = ["mixer", "Allocator"]


def mixer(positions, spins, kF: float, kM: float, effectiveness=None) -> np.ndarray:
    """M (4 x 4): thrusts t (N) -> [T (N); tau (N m)]; with ``effectiveness`` e (4,) the
    mixer of a vehicle whose rotor i gives e_i of its thrust and drag torque: M diag(e)."""
    pos = np.asarray(positions, float)
    M = np.vstack([np.ones(4), pos[:, 1], -pos[:, 0], np.asarray(spins, float) * (kM / kF)])
    if effectiveness is not None:
        M = M * np.asarray(effectiveness, float)[None, :]
    return M


class Allocator:
    """Torque u (N m) and total thrust T (N) -> rotor speed commands (rad/s), clipped.

    Parameters
    ----------
    positions : (4, 2) array
        Rotor positions (x_i, y_i), m.
    spins : (4,) array of +-1
    kF, kM : float
        Thrust (N/(rad/s)^2) and drag-torque (N m/(rad/s)^2) coefficients.
    w_min, w_max : float
        Rotor speed limits, rad/s.
    """

    def __init__(self, positions, spins, kF, kM, w_min, w_max):
        self.M = mixer(positions, spins, kF, kM)
        self.Minv = np.linalg.inv(self.M)
        self.kF, self.w_min, self.w_max = float(kF), float(w_min), float(w_max)

    def thrusts(self, thrust: float, u) -> np.ndarray:
        """Rotor thrusts t = M^-1 [T; u] (N), before any limit."""
        return self.Minv @ np.concatenate(([thrust], np.asarray(u, float)))

    def __call__(self, thrust: float, u, clip: bool = True) -> tuple[np.ndarray, bool]:
        """(w_cmd (4,), saturated): saturated when some rotor's thrust lies outside
        [k_F w_min^2, k_F w_max^2] and its speed was clipped to the limit (``clip=False``:
        not clipped, the flag still set where it would have been)."""
        t = self.thrusts(thrust, u)
        w = np.sqrt(np.maximum(t, 0.0) / self.kF)
        wc = np.clip(w, self.w_min, self.w_max) if clip else w
        sat = bool(np.any(t < self.kF * self.w_min ** 2) or np.any(t > self.kF * self.w_max ** 2))
        return wc, sat
