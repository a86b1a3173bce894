"""Bridges to other libraries, each an optional dependency imported only when used.

* :mod:`mjftc.integrations.control`: python-control (``pip install 'mjftc[control]'``):
  a scenario from per-mode ``control.StateSpace`` plants, and the flight computer as a
  discrete-time ``control.NonlinearIOSystem``.
* :mod:`mjftc.integrations.rotorpy`: RotorPy (``pip install -e '.[rotorpy]'``): the flight
  computer on RotorPy's multirotor under the scenario's Markov rotor faults.
"""
