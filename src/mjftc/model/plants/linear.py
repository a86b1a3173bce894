"""Plants that are linear in each mode, eq. (17): x' = A_i x + B_i (u + f(t)) + F_i g(t).

:class:`LinearPlant` is the base of the packaged kinds (``quadrotor``, ``matrices``): its
numpy right-hand side (:meth:`LinearPlant.rhs`, what :mod:`mjftc.sim.reference` integrates)
and the kernel code of one control interval on the regular grid (:meth:`LinearPlant.
emit_step`, RK4 with the forcing from the signal tables). A plant kind of another form (a
nonlinear vehicle) brings its own pair.
"""

from __future__ import annotations

import numpy as np

from .base import Plant

__all__ = ["LinearLoop", "LinearPlant"]


class LinearLoop:
    """A linear plant in the reference loop: the plant state is the design state, y = C_i x,
    u reaches the plant unchanged and the input-channel signal f is added at each stage."""

    uses_known_input = False

    def __init__(self, plant, system, imu_channels=None):
        self.plant, self.system, self.imu_channels = plant, system, imu_channels
        self.state_names, self.state_units = system.state_names, system.state_units
        self.command_names = system.input_names

    def initial_state(self, x0) -> np.ndarray:
        return np.array(x0, float)

    def measure(self, mode: int, x) -> np.ndarray:
        return self.system.C[mode] @ x

    def actuate(self, u, f_bar):
        return u, False

    def rhs(self, mode: int, x, command, f, g) -> np.ndarray:
        return self.plant.rhs(self.system, mode, x, command + f, g)


class LinearPlant(Plant):
    """A plant kind whose dynamics are eq. (17) with the matrices of :meth:`Plant.system`."""

    kernel = True

    @classmethod
    def loop(cls, problem) -> LinearLoop:
        return LinearLoop(cls, problem.system, cls.imu_channels(problem.scenario.plant))

    @staticmethod
    def rhs(system, mode: int, x, v, g) -> np.ndarray:
        """x' in mode ``mode`` (0-based) with the input v = u + f and the channels g."""
        return system.A[mode] @ x + system.B[mode] @ v + system.F[mode] @ g

    @staticmethod
    def emit_step(e, ctx) -> None:
        """RK4 over the whole interval for every lane, the forcing from the signal table: one
        lane loop for B_i u, then one per RK4 sub-step (stage ends at the left limits)."""
        st = ctx.st
        n = st.n
        kB, kF = st.kind("B"), st.kind("F")
        LinearPlant.emit_bu(e, ctx)
        e("for st in range(S):")
        # table values at the stage times, and the constant entries times them (the product
        # once, outside the lane loop, as the generic branch forms it)
        e("jt = 2 * S * k + 2 * st", 1)
        for sx in range(3):
            lt = "l" if sx == 2 else ""  # a sub-step's end: the left limits
            for c in range(st.nsig_f):
                if any(kB[i][c] for i in range(n)):
                    e(f"tf_{sx}_{c} = tab_f{lt}[jt + {sx}, {c}]", 1)
            for c in range(st.nsig_g):
                if any(kF[i][c] for i in range(n)):
                    e(f"tg_{sx}_{c} = tab_g{lt}[jt + {sx}, {c}]", 1)
            for i in range(n):
                for c in range(st.nsig_f):
                    if kB[i][c] == 1:
                        e(f"pb_{sx}_{i}_{c} = kc_B_{i}_{c} * tf_{sx}_{c}", 1)
                for c in range(st.nsig_g):
                    if kF[i][c] == 1:
                        e(f"pf_{sx}_{i}_{c} = kc_F_{i}_{c} * tg_{sx}_{c}", 1)
        e("for q in range(nl):", 1)
        e(f"hq = {ctx.w('H')}", 2)
        ctx.load(e, 2, ("X", "x", n), ("BU", "bu", n))
        LinearPlant._emit_forcing(e, ctx)
        LinearPlant._emit_rk4(e, 2, ctx)

    @staticmethod
    def emit_bu(e, ctx) -> None:
        """One lane loop: (B_i u)_i of every lane into the work rows BU (held over the
        interval)."""
        st = ctx.st
        n, m = st.n, st.m
        e("for q in range(nl):")
        ctx.load(e, 1, ("U", "u", m))
        for i in range(n):
            ctx.sum(e, 1, f"bu_{i}", "0.0", [ctx.term("B", i, j, f"u_{j}") for j in range(m)])
            e(f"{ctx.w('BU', i)} = bu_{i}", 1)

    @staticmethod
    def emit_segment(e, ctx) -> None:
        """One RK4 sub-step of every lane over its own segment (the interval cut at a switch
        or a signal break): the lane's h from the row H, the forcing at its three stage times
        from the rows FRC (the template forms them, in the order of :meth:`_emit_forcing`),
        then the same stages as :meth:`emit_step`: the same bits as the regular step."""
        n = ctx.st.n
        e("for q in range(nl):")
        e(f"hq = {ctx.w('H')}", 1)
        ctx.load(e, 1, ("X", "x", n))
        for sx in range(3):
            for i in range(n):
                e(f"f{sx}_{i} = {ctx.w('FRC', sx * n + i)}", 1)
        LinearPlant._emit_rk4(e, 1, ctx)

    @staticmethod
    def _emit_rk4(e, ind, ctx) -> None:
        """The four stages from x_i, hq and the forcing f{sx}_i, then x_i's new value."""
        n = ctx.st.n
        src = [f"x_{j}" for j in range(n)]
        for stage, sx, cstep in ((1, 0, None), (2, 1, "0.5"), (3, 1, "0.5"), (4, 2, "1.0")):
            if cstep is not None:
                for i in range(n):
                    e(f"xs_{i} = x_{i} + {cstep} * hq * rk{stage - 1}_{i}", ind)
                src = [f"xs_{j}" for j in range(n)]
            for i in range(n):
                ctx.sum(e, ind, f"rk{stage}_{i}", f"f{sx}_{i}",
                        [ctx.term("A", i, j, src[j]) for j in range(n)])
        for i in range(n):
            e(f"{ctx.w('X', i)} = x_{i} + (hq / 6.0) * (rk1_{i} + 2.0 * rk2_{i} + 2.0 * rk3_{i} "
              f"+ rk4_{i})", ind)

    @staticmethod
    def _emit_forcing(e, ctx) -> None:
        """f{sx}_i = (B_i u)_i + (B_i f + F_i g)_i at the three stage times sx."""
        st = ctx.st
        n = st.n
        kB, kF = st.kind("B"), st.kind("F")
        forced = [any(kB[i][c] for c in range(st.nsig_f))
                  or any(kF[i][c] for c in range(st.nsig_g)) for i in range(n)]
        for sx in range(3):
            for i in range(n):
                if not forced[i]:
                    e(f"f{sx}_{i} = bu_{i} + 0.0", 2)
                    continue
                terms = []
                for c in range(st.nsig_f):
                    terms.append(f"pb_{sx}_{i}_{c}" if kB[i][c] == 1
                                 else ctx.term("B", i, c, f"tf_{sx}_{c}"))
                for c in range(st.nsig_g):
                    terms.append(f"pf_{sx}_{i}_{c}" if kF[i][c] == 1
                                 else ctx.term("F", i, c, f"tg_{sx}_{c}"))
                ctx.sum(e, 2, "sf_", "0.0", terms)
                e(f"f{sx}_{i} = bu_{i} + sf_", 2)
