"""mjftc's flight computer in a python-control loop.

1. two per-mode plants as ``control.StateSpace`` (a double integrator per axis with mode-
   dependent stiffness and input gain) -> an mjftc scenario (``scenario_from_control``);
2. the scenario's flight computer (FAFE observer + PD law) as a discrete-time
   ``control.NonlinearIOSystem`` (``fc.to_iosys()``);
3. the loop with the zero-order-hold plant of mode 2 (``control.c2d``), closed by signal
   name with ``control.interconnect``, simulated by ``control.input_output_response``.

Run: ``python examples/python_control_loop.py`` (needs ``pip install 'mjftc[control]'``).
"""

import control as ct
import numpy as np

from mjftc.flight import FlightComputer
from mjftc.integrations.control import flight_computer_x0, scenario_from_control


def main() -> None:
    names = dict(states=["a", "b", "va", "vb"], inputs=["ua", "ub"])
    C = np.eye(4)
    plants = [ct.ss([[0, 0, 1, 0], [0, 0, 0, 1], [-k1, 0, -0.4, 0], [0, -k2, 0, -0.6]],
                    [[0, 0], [0, 0], [b, 0], [0, b]], C, 0, **names)
              for k1, k2, b in ((4.0, 9.0, 2.0), (1.0, 2.0, 1.0))]
    F = [[0, 0], [0, 0], [1, 0], [0, 1]]
    # all rates zero: the mode stays where it starts (the c2d plant below has one mode)
    sc = scenario_from_control(plants, [[0.0, 0.0], [0.0, 0.0]], F, name="pc-loop",
                               markov={"initial_mode": 2},
                               controller={"law": "pd", "kp": 9.0, "kd": 6.0},
                               simulation={"horizon": 1.0, "control_rate": 200.0},
                               initial={"x": [0.3, -0.2, 0.1, 0.0]})
    fc = FlightComputer(sc)
    fc_sys = fc.to_iosys()
    plant = ct.c2d(plants[1], fc.Ts, "zoh")  # mode 2, outputs y[0]..y[3], inputs ua, ub
    loop = ct.interconnect([plant, fc_sys], inputs=["mode"],
                           outputs=list(plant.output_labels) + list(fc_sys.output_labels),
                           name="loop")
    T = np.arange(int(round(sc.simulation.horizon / fc.Ts)) + 1) * fc.Ts
    x0 = np.concatenate([sc.initial.x, flight_computer_x0(fc)])
    resp = ct.input_output_response(loop, T, np.full((1, len(T)), 2.0), x0)
    y, u = resp.outputs[:4], resp.outputs[4:]
    print(f"{fc_sys.name}: dt = {fc_sys.dt} s, inputs {fc_sys.input_labels}, "
          f"outputs {fc_sys.output_labels}")
    print(f"{len(T)} samples to t = {T[-1]:.3f} s")
    print("x(0)   =", np.round(y[:, 0], 4))
    print("x(end) =", np.round(y[:, -1], 4))
    print("max |u| =", np.round(np.abs(u).max(axis=1), 4))


if __name__ == "__main__":
    main()
