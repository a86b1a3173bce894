"""The robustness study (issue 11): which idealisation of the paper's loop matters.

Starting from the paper's idealised loop on the rotor vehicle (``quadrotor-rotors`` with
``rigid_body = "linear"``, ``motor_lag = false``, ``saturation = false``, ideal sensors,
1 kHz, the mode known), one idealisation is removed at a time (the rows of
:data:`ROWS`), then all at once; each row is a Monte Carlo of N runs of the same seed, so
every row and observer flies the same mode paths, initial draws and sensor draws (common
random numbers). For each row: FAFE (the scenario's ``[observer]`` with ``law = "fafe"``),
the conventional law (its gains with zeta = 0) and the extended-state observer
(``law = "eso"``, default bandwidth), each with the scenario's controller (NFTSM).

Columns per (row, observer), over the N runs (:func:`run_metrics`): the fraction diverged;
over the runs that did not, the mean and 95th percentile of max |angle| after 3 s (the
largest of |phi|, |theta|, |psi| minus their set-points, rad); the 95th percentile of
RMS ||g - ghat|| (N m, each run's RMS over its samples); the mean RMS torque ||u|| (N m);
the mean fraction of samples in saturation (the allocator's flag; with
``saturation = false`` the fraction that *would* have been clipped).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ROWS", "OBSERVER_LAWS", "IDEALISED", "study_scenario", "run_metrics",
           "run_study", "COLUMNS", "late_start"]

#: the paper's idealised loop on the rotor vehicle (overrides of the scenario's sections)
IDEALISED = {
    "plant": {"rigid_body": "linear", "motor_lag": False, "saturation": False},
    "sensors": {"model": "ideal", "delay_samples": 0},
    "mode_information": {"kind": "known", "delay": 0.0},
    "simulation": {"control_rate": 1000.0},
}

#: (row label, what it changes from the idealised loop)
ROWS: tuple[tuple[str, dict], ...] = (
    ("idealised (paper)", {}),
    ("nonlinear rigid body", {"plant": {"rigid_body": "nonlinear"}}),
    ("motor lag", {"plant": {"motor_lag": True}}),
    ("saturation", {"plant": {"saturation": True}}),
    ("sensor noise", {"sensors": {"model": "imu"}}),
    ("250 Hz", {"simulation": {"control_rate": 250.0}}),
    ("detection delay 20 ms", {"mode_information": {"kind": "delayed", "delay": 0.02}}),
    ("detection delay 100 ms", {"mode_information": {"kind": "delayed", "delay": 0.1}}),
    ("mode unknown", {"mode_information": {"kind": "unknown", "delay": 0.0}}),
    # all at once: every physical idealisation off, noise on, 250 Hz and no mode information
    # (the strongest of the three mode-information rows)
    ("all at once", {"plant": {"rigid_body": "nonlinear", "motor_lag": True,
                               "saturation": True},
                     "sensors": {"model": "imu"}, "simulation": {"control_rate": 250.0},
                     "mode_information": {"kind": "unknown", "delay": 0.0}}),
)

#: the observers compared, (label, observer law)
OBSERVER_LAWS = (("FAFE", "fafe"), ("conventional", "conventional"), ("ESO", "eso"))

COLUMNS = ("diverged", "max_angle_after_3s_mean", "max_angle_after_3s_p95",
           "rms_g_err_p95", "rms_torque_mean", "saturated_fraction")


def _merge(d: dict, over: dict) -> dict:
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in d.items()}
    for sec, vals in over.items():
        out[sec] = {**out.get(sec, {}), **vals}
    return out


def study_scenario(base, row: dict, law: str):
    """The scenario of one (row, observer): ``base`` (a quadrotor-rotors Scenario) made
    idealised, then ``row``'s changes, with observer law ``law``."""
    from ..errors import ScenarioError
    from ..scenario.schema import scenario_dict, scenario_from_dict

    if base.plant.kind != "quadrotor-rotors":
        raise ScenarioError(f"plant.kind = '{base.plant.kind}': the robustness study removes "
                            "the idealisations of the rotor vehicle; use a scenario with "
                            "kind = 'quadrotor-rotors' (e.g. qdrone-rotors)")
    d = _merge(scenario_dict(base), IDEALISED)
    d = _merge(d, row)
    ob = dict(d.get("observer", {}))
    if law == "eso":
        ob = {"law": "eso"}
    else:
        ob["law"] = law
        ob.pop("bandwidth", None)
        if ob.get("zeta", 1.0) == 0.0 and law != "eso":
            ob.pop("zeta")
    d["observer"] = ob
    return scenario_from_dict(d, f"{base.name} robustness")


@dataclass
class RunMetrics:
    """Per run of a result: diverged, max |angle - x_d| after 3 s (rad), RMS ||g - ghat||
    (N m), RMS ||u|| (N m), fraction of samples saturated."""

    diverged: np.ndarray
    max_angle: np.ndarray
    rms_g_err: np.ndarray
    rms_torque: np.ndarray
    saturated: np.ndarray


def late_start(horizon: float, after: float = 3.0) -> float:
    """Where "after 3 s" starts: 3 s, or half the horizon when that is shorter than 6 s
    (short runs in tests; the files name the time used)."""
    return after if horizon >= 2.0 * after else 0.5 * horizon


def run_metrics(res, after: float = 3.0) -> RunMetrics:
    """:class:`RunMetrics` of a SimResult (NaN where a run diverged); max |angle| over the
    samples at or after :func:`late_start`."""
    after = late_start(float(res.problem.scenario.simulation.horizon), after)
    k = res.problem.second_order.k
    xd = res.problem.controller.xd
    late = res.t >= after - 1e-12
    ang = np.abs(res.x[:, :, :k] - xd[None, None, :])
    with np.errstate(invalid="ignore"):
        max_angle = np.max(ang[:, late], axis=(1, 2))
        e = res.g - res.ghat
        rms_g = np.sqrt(np.mean(np.sum(e * e, axis=2), axis=1))
        rms_u = np.sqrt(np.mean(np.sum(res.u * res.u, axis=2), axis=1))
    sat = (res.plant["saturated"].mean(axis=1) if res.plant is not None
           else np.zeros(res.x.shape[0]))
    div = np.asarray(res.diverged, bool)
    for a in (max_angle, rms_g, rms_u):
        a[div] = np.nan
    return RunMetrics(div, max_angle, rms_g, rms_u, np.where(div, np.nan, sat))


def _summary(m: RunMetrics) -> dict:
    ok = ~m.diverged

    def pct(a, q):
        return float(np.percentile(a[ok], q)) if ok.any() else float("nan")

    def mean(a):
        return float(np.mean(a[ok])) if ok.any() else float("nan")

    return {"diverged": float(m.diverged.mean()),
            "max_angle_after_3s_mean": mean(m.max_angle),
            "max_angle_after_3s_p95": pct(m.max_angle, 95),
            "rms_g_err_p95": pct(m.rms_g_err, 95), "rms_torque_mean": mean(m.rms_torque),
            "saturated_fraction": mean(m.saturated)}


def run_study(base, runs: int, seed: int, chunk: int = 64, progress=None) -> list[dict]:
    """Every (row, observer) of the study: a list of dicts (row, observer, the columns).
    ``chunk`` runs at a time (memory); runs 0..runs-1 of ``seed`` in every variant."""
    from ..errors import UsageError
    from ..scenario.assemble import build_problem
    from ..sim.engine import simulate_problem

    if runs < 1:
        raise UsageError(f"runs = {runs}: give at least 1 run per row")
    out = []
    for label, row in ROWS:
        for obs_label, law in OBSERVER_LAWS:
            pb = build_problem(study_scenario(base, row, law))
            parts = []
            for lo in range(0, runs, chunk):
                idx = np.arange(lo, min(runs, lo + chunk))
                with np.errstate(all="ignore"):
                    res = simulate_problem(pb, seed=seed, runs=idx, engine="kernel")
                parts.append(run_metrics(res))
            m = RunMetrics(*(np.concatenate([getattr(p, f) for p in parts])
                             for f in RunMetrics.__dataclass_fields__))
            out.append({"row": label, "observer": obs_label, "runs": runs, **_summary(m)})
            if progress is not None:
                progress(out[-1])
    return out
