"""A fault detector as a Markov chain conditioned on the true mode: the joint chain (r, sigma).

r(t) is the true mode (generator Pi, :mod:`mjftc.model.markov`), sigma(t) the mode the
detector reports to the flight computer. Given r = i, sigma jumps sigma -> nu at rate
mu_i^{sigma nu}:

    mu_i^{sigma i}  = 1 / tau_d          (sigma != i: the switch is found after an
                                           exponential delay of mean tau_d)
    mu_i^{sigma nu} = lambda_fa          (nu != sigma, nu != i: a false alarm / a wrong mode)
    mu_i^{sigma sigma} = -sum_{nu != sigma} mu_i^{sigma nu}.

The pair (r, sigma) is a Markov chain on N^2 states, index i N + sigma (0-based), with
generator

    G[(i, s), (j, s)] = pi_ij      (j != i: the true mode jumps, the detector has not seen it)
    G[(i, s), (i, v)] = mu_i^{s v} (v != s)

and the diagonal minus the row's other entries. tau_d -> 0 with lambda_fa = 0 is the
perfect detector (sigma = r), the paper's assumption.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ScenarioError
from .markov import Generator

__all__ = ["DetectorModel"]


@dataclass(frozen=True)
class DetectorModel:
    """``tau_d`` (s, > 0): mean detection delay; ``false_alarm`` (1/s, >= 0): rate of
    reporting each wrong mode. ``field`` names the source in messages."""

    tau_d: float
    false_alarm: float = 0.0
    field: str = "detector"

    def __post_init__(self):
        if not (isinstance(self.tau_d, (int, float)) and math.isfinite(self.tau_d)
                and self.tau_d > 0):
            raise ScenarioError(f"{self.field} delay tau_d = {self.tau_d!r} s: must be a finite "
                                "number > 0 (the mean detection delay)")
        if not (isinstance(self.false_alarm, (int, float)) and math.isfinite(self.false_alarm)
                and self.false_alarm >= 0):
            raise ScenarioError(f"{self.field} false-alarm rate {self.false_alarm!r} 1/s: must "
                                "be a finite number >= 0 (a rate; 0: no false alarms)")

    def rates(self, N: int) -> np.ndarray:
        """mu[i, sigma, nu] (N, N, N): the detector's generator given the true mode i; each
        mu[i] is a generator (rows sum to 0)."""
        mu = np.full((N, N, N), float(self.false_alarm))
        for i in range(N):
            for s in range(N):
                mu[i, s, s] = 0.0
                if s != i:
                    mu[i, s, i] = 1.0 / self.tau_d
                mu[i, s, s] = -mu[i, s].sum()
        return mu

    def joint_generator(self, Pi) -> Generator:
        """The generator of (r, sigma), index i N + sigma (module docstring)."""
        Pi = np.asarray(Pi, float)
        N = Pi.shape[0]
        mu = self.rates(N)
        G = np.zeros((N * N, N * N))
        for i in range(N):
            for s in range(N):
                a = i * N + s
                for j in range(N):
                    if j != i:
                        G[a, j * N + s] += Pi[i, j]
                for v in range(N):
                    if v != s:
                        G[a, i * N + v] += mu[i, s, v]
                G[a, a] = -G[a].sum()
        return Generator(G, field=f"{self.field} (joint chain)")

    def initial(self, p0) -> np.ndarray:
        """Joint initial distribution: the detector starts right (sigma(0) = r(0))."""
        p0 = np.asarray(p0, float)
        N = p0.size
        q = np.zeros(N * N)
        for i in range(N):
            q[i * N + i] = p0[i]
        return q
