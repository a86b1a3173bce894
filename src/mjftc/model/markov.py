"""Continuous-time Markov chains: the mode process r(t) of eqs. (15)-(16).

Convention, stated once and validated everywhere: the generator ``Pi`` has row i = "from
mode i", ``Pi[i, j] >= 0`` for i != j is the rate of jumping i -> j, and every row sums to
zero (eq. (16): ``pi_ii = -sum_{j != i} pi_ij``). Modes are 0..N-1 inside arrays and 1..N in
files, tables and figures.
"""

from __future__ import annotations

import bisect
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from ..errors import ScenarioError

__all__ = ["Generator", "ModePath", "run_rng", "run_rngs"]

#: rows must sum to zero within this fraction of the largest rate
ROW_SUM_RTOL = 1e-9


def run_rng(seed: int, run: int) -> np.random.Generator:
    """The random generator of run ``run`` of a campaign with seed ``seed``.

    Derived with :class:`numpy.random.SeedSequence` from ``(seed, run)`` alone, so a run's
    draws never depend on chunking, worker count or executor.
    """
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(int(run),)))


def run_rngs(seed: int, runs) -> Iterator[np.random.Generator]:
    """The generators of ``runs``, one after another, each in the state
    :func:`run_rng` gives it: the same draws, in a fifth of the time (a batch's draws).

    :func:`run_rng` spends 17 us a run building the SeedSequence and hashing it into PCG64's
    seed. Here the SeedSequence's pool is mixed once for ``seed`` and the runs' words are
    mixed in, and the seed words generated, for all runs at once in numpy (numpy's
    algorithm: :func:`_seed_words`); each run then sets one generator's state (PCG64's
    seeding, :func:`_pcg64_state`). The generator yielded is *one object*, re-seeded for
    each run: use it before taking the next. A check against numpy's own construction on
    the first run of every call falls back to :func:`run_rng` per run if ever they differ
    (a numpy that changed its seeding); tests/test_markov.py compares them on many seeds
    and runs."""
    runs = [int(r) for r in runs]
    seed = int(seed)
    words = _seed_words(seed, runs)
    bg = np.random.PCG64(0)
    rng = np.random.Generator(bg)
    if words is not None and runs:
        bg.state = _pcg64_state(words[0])
        if bg.state != np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(runs[0],))).state:
            words = None
    if words is None:
        for r in runs:
            yield run_rng(seed, r)
        return
    for w in words:
        bg.state = _pcg64_state(w)
        yield rng


# numpy's SeedSequence (numpy/random/bit_generator.pyx), for pool size 4
_INIT_A, _MULT_A = 0x43B0D7E5, 0x931E8875
_INIT_B, _MULT_B = 0x8B51F9DD, 0x58F38DED
_MIX_L, _MIX_R = 0xCA01F9DD, 0x4973F715
_M32 = 0xFFFFFFFF


def _u32_words(n: int) -> list[int]:
    """An int as SeedSequence reads it: 32-bit words, least significant first; 0 -> [0]."""
    out = [n & _M32] if n == 0 else []
    while n > 0:
        out.append(n & _M32)
        n >>= 32
    return out


def _seed_words(seed: int, runs: list[int]) -> np.ndarray | None:
    """(runs, 4) uint64: ``SeedSequence(seed, spawn_key=(run,)).generate_state(4,
    np.uint64)`` for every run at once; None when a run or the seed is out of this
    function's range (a negative, a run of 2^32 or more: run_rng's own path)."""
    if seed < 0 or any(r < 0 or r > _M32 for r in runs):
        return None
    ent = _u32_words(seed)
    ent = ent + [0] * (4 - len(ent))  # padded to the pool size: a spawn key follows
    hc = _INIT_A

    def hashmix(v, hc):  # (value, new hash constant); v an int or a uint64 array
        v = (v ^ hc) & _M32
        hc = (hc * _MULT_A) & _M32
        v = (v * hc) & _M32
        return v ^ (v >> 16), hc

    def mix(x, y):
        r = (_MIX_L * x - _MIX_R * y) & _M32
        return r ^ (r >> 16)

    pool = []
    for i in range(4):
        v, hc = hashmix(ent[i], hc)
        pool.append(v)
    for i_src in range(4):
        for i_dst in range(4):
            if i_src != i_dst:
                h, hc = hashmix(pool[i_src], hc)
                pool[i_dst] = mix(pool[i_dst], h)
    for extra in ent[4:]:  # a seed of more than 128 bits
        for i_dst in range(4):
            h, hc = hashmix(extra, hc)
            pool[i_dst] = mix(pool[i_dst], h)
    # the spawn key (run,): one more word per run, vectorised (uint64 holds the products)
    w = np.asarray(runs, dtype=np.uint64)
    vec = [np.full(len(runs), p, np.uint64) for p in pool]
    for i_dst in range(4):
        h, hc = hashmix(w, hc)
        vec[i_dst] = mix(vec[i_dst], h)
    # generate_state(4, uint64): 8 words from the pool in turn, little-endian pairs
    hb = _INIT_B
    out = np.empty((len(runs), 8), np.uint64)
    for i in range(8):
        v = vec[i % 4] ^ np.uint64(hb)
        hb = (hb * _MULT_B) & _M32
        v = (v * np.uint64(hb)) & np.uint64(_M32)
        out[:, i] = v ^ (v >> np.uint64(16))
    return out[:, 0::2] | (out[:, 1::2] << np.uint64(32))


_PCG_MULT = 0x2360ED051FC65DA44385DF649FCCF645
_M128 = (1 << 128) - 1


def _pcg64_state(words) -> dict:
    """PCG64's state seeded by 4 uint64 seed words (numpy's pcg64_set_seed: the state
    from words 0-1, the stream from words 2-3, two steps), as ``PCG64.state`` takes it."""
    w0, w1, w2, w3 = (int(x) for x in words)
    initstate, initseq = (w0 << 64) | w1, (w2 << 64) | w3
    inc = ((initseq << 1) | 1) & _M128
    state = (((inc + initstate) & _M128) * _PCG_MULT + inc) & _M128
    return {"bit_generator": "PCG64", "state": {"state": state, "inc": inc},
            "has_uint32": 0, "uinteger": 0}


@dataclass(frozen=True)
class ModePath:
    """One sampled path of the chain on ``[0, horizon]``.

    ``times[0] == 0`` and ``modes[k]`` (0-based) holds on ``[times[k], times[k+1])``; the
    last mode holds until the horizon. The path is right-continuous, as in eq. (15).
    """

    times: np.ndarray
    modes: np.ndarray
    horizon: float

    def mode_at(self, t: np.ndarray | float) -> np.ndarray:
        """Mode (0-based) at time(s) ``t`` (right-continuous)."""
        idx = np.searchsorted(self.times, np.asarray(t, dtype=float), side="right") - 1
        return self.modes[np.clip(idx, 0, len(self.modes) - 1)]

    @property
    def n_switches(self) -> int:
        return len(self.times) - 1

    def occupation(self, n_modes: int) -> np.ndarray:
        """Time spent in each mode, in seconds."""
        ends = np.append(self.times[1:], self.horizon)
        return np.bincount(self.modes, weights=ends - self.times, minlength=n_modes)


class Generator:
    """Validated generator (transition-rate matrix) ``Pi`` of a CTMC, eqs. (15)-(16).

    Parameters
    ----------
    Pi : array_like, shape (N, N)
        Square, finite, off-diagonal entries >= 0, rows summing to zero (row i = from mode i).
    field : str
        Name used in error messages (the scenario field the matrix came from).

    Raises
    ------
    ScenarioError
        Naming the row and the reason when ``Pi`` is not a generator.
    """

    def __init__(self, Pi, field: str = "markov.generator"):
        P = np.asarray(Pi, dtype=float)
        if P.ndim != 2 or P.shape[0] != P.shape[1] or P.shape[0] == 0:
            raise ScenarioError(
                f"{field}: must be a square N x N matrix, got shape {P.shape}; "
                "give one row per mode"
            )
        if not np.all(np.isfinite(P)):
            raise ScenarioError(f"{field}: entries must be finite; replace inf/nan entries")
        n = P.shape[0]
        scale = max(np.max(np.abs(P)), 1e-300)
        for i in range(n):
            off = np.delete(P[i], i)
            if np.any(off < 0):
                j = int(np.argmin(np.where(np.arange(n) == i, np.inf, P[i])))
                raise ScenarioError(
                    f"{field}: row {i + 1} has negative rate {float(P[i, j])!r} to mode {j + 1}; "
                    "off-diagonal rates must be >= 0"
                )
            s = P[i].sum()
            if abs(s) > ROW_SUM_RTOL * scale:
                raise ScenarioError(
                    f"{field}: row {i + 1} sums to {float(s)!r}, not 0; set the diagonal to "
                    f"{float(-off.sum())!r} (minus the sum of the row's other rates)"
                )
        self.Pi = P
        self.n_modes = n

    # ------------------------------------------------------------------ properties
    @property
    def exit_rates(self) -> np.ndarray:
        """``-pi_ii``: rate of leaving each mode (1 / mean holding time)."""
        return -np.diag(self.Pi).copy()

    def jump_chain(self) -> np.ndarray:
        """Transition matrix of the embedded jump chain (absorbing modes map to themselves)."""
        q = self.exit_rates
        J = np.zeros_like(self.Pi)
        for i in range(self.n_modes):
            if q[i] > 0:
                J[i] = self.Pi[i] / q[i]
                J[i, i] = 0.0
            else:
                J[i, i] = 1.0
        return J

    def stationary(self) -> np.ndarray:
        """Stationary distribution: ``pi^T Pi = 0``, ``sum(pi) = 1`` (least squares).

        Unique when the chain is irreducible; otherwise the minimum-norm solution is returned.
        """
        n = self.n_modes
        M = np.vstack([self.Pi.T, np.ones((1, n))])
        b = np.zeros(n + 1)
        b[-1] = 1.0
        p, *_ = np.linalg.lstsq(M, b, rcond=None)
        p = np.clip(p, 0.0, None)
        return p / p.sum()

    def transient(self, p0, t: float) -> np.ndarray:
        """Distribution at time ``t`` from ``p0``: ``p(t)^T = p0^T expm(Pi t)``."""
        return np.asarray(p0, float) @ scipy.linalg.expm(self.Pi * float(t))

    # ------------------------------------------------------------------ sampling
    def _sampling_tables(self):
        """(mean holding times 1/q_i, 0 for an absorbing mode; cumulative jump-chain rows;
        each row's last entry), as Python floats and lists, computed once per generator
        matrix (a campaign samples one path per run: recomputing them was half of the
        sampling, and numpy scalars cost more than the arithmetic in this loop)."""
        key = self.Pi.tobytes()
        memo = getattr(self, "_tables", None)
        if memo is None or memo[0] != key:
            q = self.exit_rates
            cum = np.cumsum(self.jump_chain(), axis=1)
            memo = self._tables = (key, [float(1.0 / v) if v > 0 else 0.0 for v in q],
                                   [[float(c) for c in row] for row in cum],
                                   [float(row[-1]) for row in cum])
        return memo[1:]

    def sample_path(
        self, rng: np.random.Generator, initial_mode: int, horizon: float
    ) -> ModePath:
        """Sample a path exactly: exponential holding times, then the jump chain.

        Never per-step coin flips: the switch instants are continuous random times.

        Parameters
        ----------
        rng : numpy.random.Generator
        initial_mode : int
            0-based mode at t = 0.
        horizon : float
            Path length in seconds.
        """
        # The draws, in this order, per switch: the holding time, as
        # rng.exponential(1/q_i) computes it (1/q_i times a standard exponential), then the
        # next mode from one uniform: the first j whose cumulative weight exceeds it
        # (np.searchsorted(side="right"), here bisect on the row's floats). The same bits
        # as the plain numpy loop (tests/test_markov.py), 2.2x faster.
        hold, rows, last = self._sampling_tables()
        expo, uni, top = rng.standard_exponential, rng.random, self.n_modes - 1
        times = [0.0]
        modes = [int(initial_mode)]
        t = 0.0
        i = int(initial_mode)
        while hold[i] > 0.0:
            t += hold[i] * expo()
            if t >= horizon:
                break
            i = min(bisect.bisect_right(rows[i], uni() * last[i]), top)
            times.append(t)
            modes.append(i)
        return ModePath(np.array(times), np.array(modes, dtype=np.int64), float(horizon))
