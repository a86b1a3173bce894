"""Embed mjftc's flight computer (FAFE observer + NFTSM controller) in your own loop.

The plant here is integrated by scipy between samples, the way a user's own simulator (or a
flight stack's software-in-the-loop) would run it; the flight computer only sees the
measurement and the mode at each sample. The result is checked against ``mjftc.simulate``.

    python examples/flight_loop.py [horizon_s]
"""

import sys

import numpy as np
from scipy.integrate import solve_ivp

import mjftc

horizon = float(sys.argv[1]) if len(sys.argv) > 1 else 1.0
scenario = mjftc.load_scenario("paper")
fc = mjftc.FlightComputer(scenario)
fc.reset()

# the vehicle: the paper's attitude model in mode 1 (healthy) throughout, with its faults
pb = fc.problem
A, B, C, F = (M[0] for M in (pb.system.A, pb.system.B, pb.system.C, pb.system.F))
signals = pb.signals
x = np.array(scenario.initial.x, float)
steps = int(round(horizon / fc.Ts))
breaks = signals.breaks()

for k in range(steps):
    t = k * fc.Ts
    u = fc.step(t, C @ x, mode=1)  # the flight computer: one sample
    cuts = [t, *breaks[(breaks > t) & (breaks < t + fc.Ts)], t + fc.Ts]
    # the plant: u held, the interval split where the faults jump
    for a, b in zip(cuts[:-1], cuts[1:], strict=True):

        def rhs(tt, z, u=u):
            f = signals.evaluate("f", [tt], left=True)[0]
            g = signals.evaluate("g", [tt], left=True)[0]
            return A @ z + B @ (u + f) + F @ g

        x = solve_ivp(rhs, (a, b), x, method="DOP853", rtol=1e-10, atol=1e-12).y[:, -1]

print(f"after {horizon:g} s: attitude {np.round(x[:3], 4)} rad, fault estimate "
      f"{np.round(fc.ghat, 4)} N m")

# the same run by the compiled engine, on the same (healthy, never switching) mode path
from mjftc.model.markov import ModePath  # noqa: E402
from mjftc.sim.engine import simulate_problem  # noqa: E402

_, pb = mjftc.api.prepare(scenario, horizon=horizon)
res = simulate_problem(pb, seed=1, paths=[ModePath(np.zeros(1), np.zeros(1, int), horizon)])
print(f"difference from mjftc.simulate: {np.max(np.abs(res.x[0, -1] - x)):.2e}")
