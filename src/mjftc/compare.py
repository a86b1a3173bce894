"""Comparisons of observers and controllers on one identical mode path (Section 4, Figs. 5-10).

Every variant (observer law x controller law) of one comparison runs on the *same* mode path,
the same signals and the same initial state: the path is drawn once with
``problem.draw_run(seed, 0)`` and forced on every simulation (``paths=[path]``).

Baseline tuning rule (:func:`tune_baselines`): equal secant bandwidth
------------------------------------------------------------------------
The baselines are never tuned by hand. Every law shares with the NFTSM the reaching rate
``epsilon``, the switching gain ``eta``, its boundary layer, ``chi`` and ``z2_floor``; the one
free gain of each baseline is set so that its *nominal sliding phase* (no disturbance, perfect
estimates, on s = 0) takes the NFTSM's time T_s to bring |z1| from the initial amplitude A to
the settle band b (``simulation.settle_band``):

    T_s = int_b^A dz / ( (k2 (z + k1^-1 z^gamma))^(q/p) + chi z )       (NFTSM, eq. (32), s = 0)

i.e. the same average exponential rate ("secant bandwidth") c_eq = ln(A / b) / T_s. Then

- ``smc``: slope c = c_eq (on s = z1' + c z1 = 0, z1 decays as exp(-c t): A -> b in T_s);
- ``ntsm``: k2 solves int_b^A dz / ((k2 z)^(q/p) + chi z) = T_s (per axis);
- ``pd``: closed-loop poles at -c_eq and -epsilon: kp = c_eq epsilon, kd = c_eq + epsilon
  (the linear law that "reaches" at epsilon and "slides" at c_eq). With eta = 0 this is the
  SMC law exactly (a linear surface without switching is a PD), so the two rows coincide.

A is the largest |x1(0) - x_d| over the axes (the slowest axis; NTSM's k2 is matched per axis
with each axis's own A), floored at 10 b. A gain the scenario sets explicitly (present in
``controller.model_fields_set``) and meant for that law is kept: ``c`` for SMC, ``kp``/``kd``
for PD, ``k2`` for NTSM only when the scenario's own law is ``ntsm`` (otherwise ``k2`` is the
NFTSM's gain and serves as the reference).

Metrics (columns of ``comparison.csv``)
---------------------------------------
``variant``, ``observer``, ``controller``, ``tuning`` (the gains set by the rule, or
"scenario"), ``diverged``;
``resp_<t>s``: estimation response time after the fault onset at t (s): the time after the
onset for |g_c - ghat_c| to enter and stay within 10 % of the amplitude of the channel, the
amplitude being max |g_c| over the segment up to the next onset; the stay is required up to
the next onset only (:func:`segment_response_time`; ``mjftc.metrics.response_time`` requires
it to the end of the record, which a later onset breaks). The column is the worst channel
among those that jump at t; ``resp_<t>s_g<c>`` per channel. Onsets are the discontinuities of
g (:func:`fault_onsets`); empty when the segment never settles;
``switch_est_peak``: max |g_c - ghat_c| within 0.1 s after any mode switch (N m): the
sampled-data transient of a switch (the mode changes between samples);
``ss_est_rms``: RMS of ||g - ghat|| over the last 70 % of the horizon (N m), ``ss_est_rel``
the same divided by RMS ||g||;
``settle_<state>`` (s, ``mjftc.metrics.settling_time`` with the settle band, empty = never)
and ``overshoot_<state>`` (fraction of |x1(0) - x_d|) per attitude axis;
``settle_max``: the worst axis; ``z1_late_max``: max over axes and t >= 0.3 T of |z1_a| (rad);
``iae``, ``ise``: integrals of ||z1|| and ||z1||^2 over the horizon;
``energy``: int ||u||^2 dt (N^2 m^2 s); ``u_peak``: max |u_j| (N m);
``chattering``: total variation of u (summed over inputs) per second (N m / s);
``chattering_net``: the same for u + f, which removes the known nonlinearity's compensation
(-f = -5 sin(pi t) in the paper) that dominates the first.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import UsageError
from .metrics import iae, ise, overshoot, rms, settling_time, total_variation
from .scenario.schema import Scenario

__all__ = ["OBSERVERS", "CONTROLLERS", "Variant", "Claim", "fault_onsets",
           "segment_response_time", "sliding_time", "tune_baselines", "run_comparison",
           "variant_metrics", "comparison_csv", "comparison_md", "evaluate_claims",
           "summary_md", "write_comparison", "reproduce_comparisons"]

#: "eso": the extended-state observer designed on its own for zeta = 0 (observer.law = "fafe",
#: zeta = 0), next to "conventional" (the FAFE's gains with zeta = 0, the paper's comparison)
OBSERVERS = ("fafe", "conventional", "eso")
CONTROLLERS = ("nftsm", "ntsm", "smc", "pd")
#: s, window after a mode switch in which the estimation transient peak is measured
SWITCH_WINDOW = 0.1
#: relative RMS estimation error (last 70 %) below which an estimate counts as "accurate"
ACCURATE_REL = 0.10


# ----------------------------------------------------------------------------- signal metrics
def fault_onsets(t, g, ratio: float = 20.0, tol: float = 1e-9) -> list[tuple[float, list[int]]]:
    """Discontinuities of g: ``[(t_onset, [channels that jump]), ...]``.

    A jump between samples k and k+1 of channel c is a step |g[k+1] - g[k]| larger than
    ``ratio`` times both neighbouring steps (and than ``tol``); the onset time is t[k+1], the
    first sample of the new segment. A nonzero g(0) counts as an onset at t[0].
    """
    t = np.asarray(t, float)
    g = np.asarray(g, float)
    if g.ndim == 1:
        g = g[:, None]
    d = np.abs(np.diff(g, axis=0))
    found: dict[int, list[int]] = {}
    for c in range(g.shape[1]):
        if abs(g[0, c]) > tol:
            found.setdefault(-1, []).append(c)
        dc = d[:, c]
        left = np.concatenate([[0.0], dc[:-1]])
        right = np.concatenate([dc[1:], [0.0]])
        jump = (dc > tol) & (dc > ratio * left) & (dc > ratio * right)
        for k in np.flatnonzero(jump):
            found.setdefault(int(k), []).append(c)
    return [(float(t[k + 1]), sorted(ch)) for k, ch in sorted(found.items())]


def segment_response_time(t, err, amplitude, t_onset, t_end=math.inf, fraction=0.1):
    """Time after ``t_onset`` for |err| to enter and stay within ``fraction * amplitude`` on
    [t_onset, t_end); None when it is outside at the last sample before ``t_end``."""
    t = np.asarray(t, float)
    err = np.abs(np.asarray(err, float))
    sel = (t >= t_onset) & (t < t_end)
    if not sel.any() or not np.all(np.isfinite(err[sel])):
        return None
    ts, es = t[sel], err[sel]
    outside = np.flatnonzero(es > fraction * amplitude)
    if outside.size == 0:
        return 0.0
    k = outside[-1] + 1
    return float(ts[k] - t_onset) if k < ts.size else None


# ----------------------------------------------------------------------------- tuning rule
def _as_axes(v, k):
    a = np.asarray(v, float)
    return np.full(k, float(a)) if a.ndim == 0 else a.astype(float)


def sliding_time(A: float, b: float, k2: float, pq: float, k1inv: float = 0.0,
                 gamma: float = 2.0, chi: float = 0.0) -> float:
    """Nominal time on the terminal surface s = 0 (eq. (32)) for |z1| to go from A to b.

    On s = z1 + k1^-1 sig(z1)^gamma + k2^-1 sig(z2)^(p/q) = 0 with z1' = z2 - chi z1:
    z1' = -(k2 (z1 + k1^-1 z1^gamma))^(q/p) - chi z1 for z1 > 0. ``k1inv = 0`` is the NTSM.
    """
    from scipy.integrate import quad

    def inv_rate(z):
        return 1.0 / ((k2 * (z + k1inv * z**gamma)) ** (1.0 / pq) + chi * z)

    val, _ = quad(inv_rate, b, A, limit=200)
    return float(val)


def tune_baselines(ctrl, x0, xd, band: float) -> dict:
    """The equal-secant-bandwidth rule (module docstring) from the NFTSM gains in ``ctrl``.

    Returns ``{"A": .., "b": .., "T_s": .., "c_eq": .., "smc": {"c"}, "ntsm": {"k2"},
    "pd": {"kp", "kd"}}``; ``ntsm.k2`` is a list, one per axis.
    """
    from scipy.optimize import brentq

    from .control import CONTROLLERS

    if ctrl.law != "nftsm":  # the reference: the NFTSM with the gains the two laws share
        ctrl = CONTROLLERS.params_for("nftsm", ctrl)
    xd = np.asarray(xd, float)
    k = xd.size
    amp = np.maximum(np.abs(np.asarray(x0, float)[:k] - xd), 10.0 * band)
    k1inv = 1.0 / _as_axes(ctrl.k1, k)
    k2 = _as_axes(ctrl.k2, k)
    pq, gam, chi, eps = ctrl.p / ctrl.q, float(ctrl.gamma), float(ctrl.chi), float(ctrl.epsilon)
    Ts = np.array([sliding_time(amp[a], band, k2[a], pq, k1inv[a], gam, chi) for a in range(k)])
    k2_ntsm = []
    for a in range(k):
        def f(logk, a=a):
            return sliding_time(amp[a], band, math.exp(logk), pq, 0.0, gam, chi) - Ts[a]
        k2_ntsm.append(float(math.exp(brentq(f, math.log(k2[a]) - 20, math.log(k2[a]) + 20,
                                             xtol=1e-10))))
    w = int(np.argmax(amp))
    c_eq = math.log(amp[w] / band) / Ts[w]
    return {"A": float(amp[w]), "b": float(band), "axis": w, "T_s": float(Ts[w]),
            "c_eq": float(c_eq), "smc": {"c": c_eq}, "ntsm": {"k2": k2_ntsm},
            "pd": {"kp": c_eq * eps, "kd": c_eq + eps}}


def _apply_tuning(sc: Scenario, law: str, rule: dict, base_law: str) -> str:
    """Set the rule's gains of ``law`` on ``sc.controller`` unless the file set them."""
    ctrl = sc.controller
    explicit = ctrl.model_fields_set
    if law == "nftsm":
        return "scenario"
    if law == "ntsm" and base_law == "ntsm" and "k2" in explicit:
        return "scenario (k2 set explicitly)"
    keys = {"smc": ("c",), "ntsm": ("k2",), "pd": ("kp", "kd")}[law]
    if law != "ntsm" and any(kk in explicit for kk in keys):
        return f"scenario ({', '.join(kk for kk in keys if kk in explicit)} set explicitly)"
    parts = []
    for kk in keys:
        v = rule[law][kk]
        setattr(ctrl, kk, v)
        parts.append(f"{kk}=" + ("[" + ", ".join(f"{x:.4g}" for x in v) + "]"
                                 if isinstance(v, list) else f"{v:.4g}"))
    return "rule: " + " ".join(parts)


# ----------------------------------------------------------------------------- running
@dataclass
class Variant:
    """One observer x controller run of a comparison."""

    label: str
    observer: str
    controller: str
    scenario: Scenario
    result: object
    tuning: str
    metrics: dict = field(default_factory=dict)


def _check_names(observers, controllers):
    obs = [o.strip() for o in observers if o.strip()]
    ctl = [c.strip() for c in controllers if c.strip()]
    if not obs:
        raise UsageError(f"--observers: empty; give one or more of {', '.join(OBSERVERS)}")
    if not ctl:
        raise UsageError(f"--controllers: empty; give one or more of {', '.join(CONTROLLERS)}")
    for kind, names, valid in (("observers", obs, OBSERVERS), ("controllers", ctl, CONTROLLERS)):
        for nm in names:
            if nm not in valid:
                raise UsageError(f"--{kind}: unknown {kind[:-1]} {nm!r}; valid: "
                                 f"{', '.join(valid)}")
        if len(set(names)) != len(names):
            raise UsageError(f"--{kind}: {','.join(names)} repeats a name; give each once")
    return obs, ctl


def run_comparison(scenario: Scenario | str, observers: Sequence[str] = OBSERVERS,
                   controllers: Sequence[str] = CONTROLLERS, seed: int | None = None, *,
                   horizon: float | None = None, tune: bool = True,
                   extra: Sequence[tuple[str, str, str, dict]] = ()) -> list[Variant]:
    """Simulate every observer x controller variant on one identical mode path.

    Parameters
    ----------
    scenario : Scenario or str
    observers, controllers : names from :data:`OBSERVERS`, :data:`CONTROLLERS`
    seed : int, optional
        Overrides ``simulation.seed``; the path of run 0 of that seed is used by all variants.
    horizon : float, optional
        Overrides ``simulation.horizon`` (s).
    tune : bool
        Apply :func:`tune_baselines` to the baselines (module docstring).
    extra : (label, observer, controller, controller overrides) tuples
        Further variants with the given controller fields and no tuning.

    Returns
    -------
    list of Variant, in the order observers x controllers, then ``extra``; each has its
    metrics (:func:`variant_metrics`).
    """
    from .api import prepare, switch_law
    from .sim.engine import simulate_problem

    obs, ctl = _check_names(observers, controllers)
    base_sc, base_pb = prepare(scenario, seed=seed, horizon=horizon)
    seed = base_sc.simulation.seed
    base_law = base_sc.controller.law
    _, _, _, path = base_pb.draw_run(seed, 0)
    rule = tune_baselines(base_sc.controller, base_pb.x0, base_pb.xd,
                          base_sc.simulation.settle_band)
    specs = [(f"{o}+{c}", o, c, None) for o in obs for c in ctl] + list(extra)
    # build every problem first: bad input fails before anything is simulated or written
    built = []
    for label, o, c, over in specs:
        sc = base_sc.model_copy(deep=True)
        sc.base_dir = base_sc.base_dir
        if o == "eso":
            sc.observer = switch_law(sc.observer, "observer", "fafe")
            sc.observer.zeta = 0.0
        elif o != sc.observer.law:
            sc.observer = switch_law(sc.observer, "observer", o)
        if c != sc.controller.law:
            sc.controller = switch_law(sc.controller, "controller", c)
        if over is not None:
            for kk, v in over.items():
                setattr(sc.controller, kk, v)
            how = ("given: " + " ".join(f"{kk}={v}" for kk, v in over.items()) if over
                   else "scenario gains, no tuning")
        elif tune:
            how = _apply_tuning(sc, c, rule, base_law)
        else:
            how = "scenario"
        _, pb = prepare(sc)
        built.append((label, o, c, sc, pb, how))
    out = []
    for label, o, c, sc, pb, how in built:
        res = simulate_problem(pb, seed=seed, paths=[path])
        v = Variant(label, o, c, sc, res, how)
        v.metrics = variant_metrics(res)
        out.append(v)
    return out


# ----------------------------------------------------------------------------- metrics
def _none(x):
    return None if x is None or not np.isfinite(x) else float(x)


def variant_metrics(res, q: int = 0) -> dict:
    """The comparison metrics of run ``q`` (module docstring, ``comparison.csv`` columns)."""
    pb = res.problem
    sc = pb.scenario
    t = res.t
    T = pb.horizon
    k = pb.second_order.k
    names = pb.system.state_names[:k]
    x, g, gh, u = res.x[q], res.g[q], res.ghat[q], res.u[q]
    xd = pb.xd
    band = sc.simulation.settle_band
    m: dict = {"diverged": bool(res.diverged[q]), "seed": int(res.seed)}
    onsets = fault_onsets(t, g)
    switches = np.asarray(res.paths[q].times[1:], float)
    resp = {}
    for j, (t0, chans) in enumerate(onsets):
        t1 = onsets[j + 1][0] if j + 1 < len(onsets) else math.inf
        later = switches[switches > t0]
        if later.size:
            t1 = min(t1, float(later[0]))
        seg = (t >= t0) & (t < t1)
        per = {}
        for c in chans:
            amp = float(np.nanmax(np.abs(g[seg, c])))
            per[c + 1] = segment_response_time(t, g[:, c] - gh[:, c], amp, t0, t1)
        worst = None if any(v is None for v in per.values()) else max(per.values())
        resp[t0] = {"worst": worst, "per_channel": per}
    m["onsets"] = [t0 for t0, _ in onsets]
    m["response"] = resp
    egc = np.abs(g - gh)
    peaks = [np.nanmax(egc[(t >= ts) & (t < ts + SWITCH_WINDOW)]) for ts in switches
             if np.any((t >= ts) & (t < ts + SWITCH_WINDOW))]
    m["switch_est_peak"] = _none(max(peaks)) if peaks else None
    late = t >= 0.3 * T
    egn = np.linalg.norm(g - gh, axis=1)
    gn = np.linalg.norm(g, axis=1)
    m["ss_est_rms"] = _none(rms(egn[late]))
    m["ss_est_rel"] = _none(rms(egn[late]) / rms(gn[late])) if rms(gn[late]) > 0 else None
    z1 = x[:, :k] - xd
    st, os_ = {}, {}
    for a in range(k):
        st[names[a]] = settling_time(t, x[:, a], xd[a], band)
        os_[names[a]] = _none(overshoot(x[:, a], xd[a]))
    m["settle"] = st
    m["settle_max"] = None if any(v is None for v in st.values()) else max(st.values())
    m["overshoot"] = os_
    zn = np.linalg.norm(z1, axis=1)
    m["z1_late_max"] = _none(np.nanmax(np.abs(z1[late])))
    m["iae"] = _none(iae(t, zn))
    m["ise"] = _none(ise(t, zn))
    un2 = np.sum(u**2, axis=1)
    m["energy"] = _none(np.trapezoid(un2, t))
    m["u_peak"] = _none(np.nanmax(np.abs(u)))
    dur = t[-1] - t[0]
    m["chattering"] = _none(np.sum(total_variation(u)) / dur)
    prm = pb.draw_run(res.seed, int(res.runs[q]))[2]
    f = pb.signals.evaluate("f", t, prm if len(prm) else None)
    m["chattering_net"] = _none(np.sum(total_variation(u + f)) / dur)
    m["settle_band"] = band
    m["horizon"] = T
    return m


def _fmt(v, spec=".4g"):
    if v is None:
        return ""
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, (int, float)):
        return format(v, spec)
    return str(v)


def _rows(variants: Sequence[Variant]) -> tuple[list[str], list[list]]:
    v0 = variants[0]
    onsets = v0.metrics["onsets"]
    names = list(v0.metrics["settle"])
    cols = ["variant", "observer", "controller", "tuning", "diverged"]
    for t0 in onsets:
        cols.append(f"resp_{t0:g}s")
        cols += [f"resp_{t0:g}s_g{c}" for c in v0.metrics["response"][t0]["per_channel"]]
    cols += ["switch_est_peak", "ss_est_rms", "ss_est_rel"]
    cols += [f"settle_{n}" for n in names] + ["settle_max"] + [f"overshoot_{n}" for n in names]
    cols += ["z1_late_max", "iae", "ise", "energy", "u_peak", "chattering", "chattering_net"]
    rows = []
    for v in variants:
        m = v.metrics
        row = [v.label, v.observer, v.controller, v.tuning, m["diverged"]]
        for t0 in onsets:
            r = m["response"].get(t0, {"worst": None, "per_channel": {}})
            row.append(r["worst"])
            row += [r["per_channel"].get(c) for c in v0.metrics["response"][t0]["per_channel"]]
        row += [m["switch_est_peak"], m["ss_est_rms"], m["ss_est_rel"]]
        row += [m["settle"][n] for n in names] + [m["settle_max"]]
        row += [m["overshoot"][n] for n in names]
        row += [m[kk] for kk in ("z1_late_max", "iae", "ise", "energy", "u_peak", "chattering",
                                 "chattering_net")]
        rows.append(row)
    return cols, rows


def comparison_csv(variants: Sequence[Variant]) -> str:
    """``comparison.csv`` text: one row per variant (columns in the module docstring)."""
    import csv
    import io

    cols, rows = _rows(variants)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for row in rows:
        w.writerow([_fmt(x, ".10g") for x in row])
    return buf.getvalue()


def _rule_text(variants: Sequence[Variant]) -> str:
    sc = variants[0].scenario
    from .api import prepare

    _, pb = prepare(sc)
    r = tune_baselines(sc.controller, pb.x0, pb.xd, sc.simulation.settle_band)
    return (f"Baseline tuning (equal secant bandwidth, `mjftc.compare.tune_baselines`): the "
            f"NFTSM's nominal sliding phase takes T_s = {r['T_s']:.4g} s to bring |z1| from "
            f"A = {r['A']:.4g} rad to the band b = {r['b']:.4g} rad, an average rate "
            f"c_eq = ln(A/b)/T_s = {r['c_eq']:.4g} 1/s. SMC: c = c_eq; NTSM: k2 per axis "
            "with the same nominal sliding time ("
            + ", ".join(f"{x:.4g}" for x in r["ntsm"]["k2"]) + ");"
            f" PD: poles -c_eq and -epsilon (kp = {r['pd']['kp']:.4g}, kd = {r['pd']['kd']:.4g})."
            " All share epsilon, eta, the boundary layer, chi and z2_floor with the NFTSM. "
            "Gains a scenario sets explicitly are kept (see the `tuning` column). With eta = 0 "
            "SMC and PD are the same linear law, so their rows coincide.")


def comparison_md(variants: Sequence[Variant], title: str = "Comparison") -> str:
    """``comparison.md``: the tuning rule and the table (empty cell = never / not defined)."""
    cols, rows = _rows(variants)
    v0 = variants[0]
    sc = v0.scenario
    lines = [f"# {title}", "",
             f"Scenario `{sc.name}`, seed {v0.metrics['seed']}, "
             f"horizon {v0.metrics['horizon']:g} s;"
             f" every variant on the identical mode path ({v0.result.paths[0].n_switches} "
             "switches), signals and initial state.", "", _rule_text(variants), "",
             "Columns: `resp_<t>s` estimation response time after the fault onset at t (worst "
             "channel; 10 % of the segment's amplitude, staying until the next onset or mode "
             "switch) "
             "[s]; `switch_est_peak` max |g_c - ghat_c| within 0.1 s after a mode switch [N m]; "
             "`ss_est_rms` RMS ||g - ghat|| over the last 70 % [N m] (`_rel`: / RMS ||g||); "
             f"`settle_*` settling time into ±{v0.metrics['settle_band']:g} rad [s] (empty: "
             "never); `overshoot_*` fraction of the initial error; `z1_late_max` max |z1_a| "
             "over axes and the last 70 % [rad]; `iae` [rad s], `ise` [rad² s]; "
             "`energy` ∫||u||² dt "
             "[N² m² s]; `u_peak` [N m]; `chattering` TV(u)/s, `chattering_net` TV(u + f)/s "
             "[N m/s]. Definitions: `mjftc.compare` docstring.", ""]
    lines.append("| " + " | ".join(cols) + " |")
    lines.append("|" + "---|" * len(cols))
    for row in rows:
        lines.append("| " + " | ".join(_fmt(x) for x in row) + " |")
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------- claims
@dataclass
class Claim:
    """One claim of Section 4 and what our measurements say about it."""

    quote: str
    verdict: str  # "supported" | "not supported" | "partly supported" | "not shown by one path"
    evidence: str


def _lt(a, b):
    """a < b where None means "never" (+inf); None when both are None."""
    if a is None and b is None:
        return None
    return (b is None) if a is None or b is None else a < b


def _s(v, unit="s"):
    return "never" if v is None else f"{v:.4g} {unit}".rstrip()


def evaluate_claims(metrics: dict[str, dict], seed: int, *, fafe="fafe+nftsm",
                    conventional="conventional+nftsm", ours="fafe+nftsm",
                    ref43="fafe+ntsm", same_gains: str | None = None) -> list[Claim]:
    """Judge the claims of Section 4 from variant metrics (``{label: variant_metrics}``).

    Pure function of the measured numbers: pass synthetic metrics to test it.
    """
    out = []
    F, C = metrics.get(fafe), metrics.get(conventional)
    q1 = ("\"The observer method proposed in this paper has a shorter response time [...] "
          "than the method proposed in [42].\"")
    q2 = "\"[...] and smaller steady-state error than the method proposed in [42].\""
    if F is None or C is None:
        out.append(Claim(q1, "not evaluated", f"needs variants {fafe} and {conventional}"))
        out.append(Claim(q2, "not evaluated", f"needs variants {fafe} and {conventional}"))
    else:
        parts, wins = [], []
        for t0 in F["onsets"]:
            a, b = F["response"][t0]["worst"], C["response"].get(t0, {}).get("worst")
            wins.append(_lt(a, b))
            parts.append(f"onset t = {t0:g} s: FAFE {_s(a)}, conventional {_s(b)}")
        if not wins:
            verdict, why = "not evaluated", "g has no onset in this scenario"
        elif all(w is True for w in wins):
            verdict, why = "supported", "FAFE responds faster at every onset"
        elif any(w is True for w in wins):
            verdict, why = "partly supported", "FAFE responds faster at some onsets only"
        else:
            verdict, why = "not supported", "FAFE is not faster at any onset"
        out.append(Claim(q1, verdict, f"{why}; " + "; ".join(parts)
                         + f" (10 % band of the segment amplitude; seed {seed})"))
        a, b = F["ss_est_rms"], C["ss_est_rms"]
        ok = a is not None and b is not None and a < b
        out.append(Claim(q2, "supported" if ok else "not supported",
                         f"RMS ||g - ghat|| over the last 70 %: FAFE {_s(a, 'N m')} "
                         f"({_s(F['ss_est_rel'] and 100 * F['ss_est_rel'], '%')} of RMS ||g||), "
                         f"conventional {_s(b, 'N m')} "
                         f"({_s(C['ss_est_rel'] and 100 * C['ss_est_rel'], '%')}); seed {seed}"
                         + ("" if ok else "; the FAFE error is not smaller")))
    # accuracy of both observers
    q3 = ("\"both observers have an accurate estimation of faults and disturbances\" "
          "(faults and disturbances observed successfully)")
    obs_m = {k: v for k, v in ((fafe, F), (conventional, C)) if v is not None}
    if obs_m:
        rel = {k: v["ss_est_rel"] for k, v in obs_m.items()}
        ok = all(r is not None and r < ACCURATE_REL for r in rel.values())
        out.append(Claim(q3, "supported" if ok else "not supported",
                         "RMS ||g - ghat|| / RMS ||g|| over the last 70 %: "
                         + ", ".join(f"{k} {_s(None if r is None else 100 * r, '%')}"
                                     for k, r in rel.items())
                         + f" (accurate: < {100 * ACCURATE_REL:g} %); the conventional law "
                         "[42] is run with the FAFE's L, T, Lambda and zeta = 0, whose "
                         f"poles differ (`mjftc verify`); seed {seed}"))
    # NFTSM faster than [43]
    q4 = ("\"The state responses in Figures 7 and 8 have faster responses than those in "
          "Figures 9 and 10.\" (NFTSM converges faster than [43])")
    O, R = metrics.get(ours), metrics.get(ref43)
    if O is None or R is None:
        out.append(Claim(q4, "not evaluated", f"needs variants {ours} and {ref43}"))
    else:
        faster = _lt(O["settle_max"], R["settle_max"])
        ev = (f"attitude settling time (worst axis, band {O['settle_band']:g} rad): NFTSM "
              f"{_s(O['settle_max'])}, {ref43} tuned to equal secant bandwidth "
              f"{_s(R['settle_max'])}; IAE {O['iae']:.4g} vs {R['iae']:.4g} rad s")
        if O["settle_max"] is not None and R["settle_max"] is not None:
            ev += f" (settling-time ratio NFTSM/NTSM {O['settle_max'] / R['settle_max']:.3g})"
        S = metrics.get(same_gains) if same_gains else None
        if S is not None:
            ev += (f"; NTSM with the NFTSM's own k2 (fast term removed): "
                   f"{_s(S['settle_max'])}, IAE {S['iae']:.4g} rad s")
        others = [(k, v) for k, v in metrics.items() if k not in (ours, ref43, same_gains)
                  and k.startswith(ours.split("+")[0] + "+") and "nftsm" not in k]
        if others:
            ev += "; other baselines: " + ", ".join(f"{k} {_s(v['settle_max'])}"
                                                     for k, v in others)
        if faster is True:
            verdict = "supported"
        elif faster is None:
            verdict = "not supported"
            ev += "; neither settles"
        else:
            verdict = "not supported"
            ev += ("; the NFTSM does not settle sooner than the NTSM of equal nominal speed: "
                   "with equal bandwidth the fast term buys no speed")
            if S is not None and _lt(O["settle_max"], S["settle_max"]):
                verdict = "partly supported"
                ev += ("; it is faster only than an NTSM with the same k2, which is slower by "
                       "construction (dropping k1^-1 sig(z1)^gamma lowers the surface gain)")
        out.append(Claim(q4, verdict, ev + f"; seed {seed}"))
        q5 = ("\"the method proposed by this paper can do well with actuator faults and "
              "disturbances, and finally converge to zero\"")
        z = O["z1_late_max"]
        band = O["settle_band"]
        if z is None:
            out.append(Claim(q5, "not supported", "the run diverged"))
        elif z < band:
            out.append(Claim(q5, "partly supported",
                             f"max |z1_a| over axes and the last 70 %: {z:.3g} rad, inside the "
                             f"{band:g} rad band but not zero: with eta = 0 the estimation "
                             f"residual keeps it in a neighbourhood (NOTES item 7); seed {seed}"))
        else:
            out.append(Claim(q5, "not supported",
                             f"max |z1_a| over axes and the last 70 %: {z:.3g} rad, outside the "
                             f"{band:g} rad band; seed {seed}"))
    out.append(Claim("\"the original system is ensured to be stochastic stable\" (Theorem 1)",
                     "not shown by one path",
                     "stochastic stability is a statement about E int ||e||^2 dt over all "
                     "mode paths; one simulated path cannot show it. Use `mjftc montecarlo` "
                     "(many paths) and `mjftc verify` (exact mean-square test of the linear "
                     "error dynamics)."))
    return out


def summary_md(claims: Sequence[Claim], seed: int, extra: str = "") -> str:
    """``summary.md``: one line per claim with verdict and numbers."""
    lines = ["# Section 4 claims against our measurements", "",
             f"All numbers are computed from the runs of this directory (seed {seed}, one "
             "mode path shared by every variant); definitions in `comparison.md`.", ""]
    if extra:
        lines += [extra, ""]
    lines += ["| claim (Section 4) | verdict | measured |", "|---|---|---|"]
    for c in claims:
        lines.append(f"| {c.quote} | **{c.verdict}** | {c.evidence} |")
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------- figures/output
def _pick(variants, observer=None, controller=None):
    return [v for v in variants if (observer is None or v.observer == observer)
            and (controller is None or v.controller == controller)]


def comparison_figures(variants: Sequence[Variant], outdir: Path) -> list[Path]:
    """Overlays: estimates of every observer (first controller), states of every controller
    (first observer), and the mode path."""
    from .plots import fig_estimates, fig_modes, fig_states, save

    outdir = Path(outdir)
    v0 = variants[0]
    ctl0 = "nftsm" if _pick(variants, controller="nftsm") else v0.controller
    obs0 = "fafe" if _pick(variants, observer="fafe") else v0.observer
    ests = [(v.label, v.result, 0) for v in _pick(variants, controller=ctl0)]
    sts = [(v.label, v.result, 0) for v in _pick(variants, observer=obs0)]
    return [
        save(fig_modes([(v0.label, v0.result, 0)], title="Mode path r(t) shared by all variants"),
             outdir / "modes.png"),
        save(fig_estimates(ests, title=f"Fault/disturbance estimates by observer ({ctl0})"),
             outdir / "estimates.png"),
        save(fig_states(sts, "x1", f"Attitude by controller ({obs0} observer)"),
             outdir / "attitude.png"),
        save(fig_states(sts, "x2", f"Angular rates by controller ({obs0} observer)"),
             outdir / "rates.png"),
    ]


def write_comparison(variants: Sequence[Variant], out: Path, *, figures: bool = True,
                     trajectories: bool = True, title: str = "Comparison") -> None:
    """Write per-variant directories, comparison.csv, comparison.md and overlay figures into
    ``out`` (an existing, staged directory)."""
    from .io import atomic_write_text
    from .report import write_run_files

    out = Path(out)
    if trajectories:
        for v in variants:
            write_run_files(v.result, out / v.label, figures=False)
    atomic_write_text(out / "comparison.csv", comparison_csv(variants))
    atomic_write_text(out / "comparison.md", comparison_md(variants, title=title))
    if figures:
        comparison_figures(variants, out / "figures")


def reproduce_comparisons(tmp: Path, sc: Scenario, res) -> Iterator[str]:
    """The comparisons of Section 4 for ``mjftc reproduce``: Figs. 5-10, comparison.csv/md,
    summary.md (``mjftc compare`` writes each variant's trajectory); yields progress lines."""
    from .plots import fig_estimates, fig_modes, fig_states, save

    tmp = Path(tmp)
    seed = sc.simulation.seed
    same = ("fafe+ntsm(same gains)", "fafe", "ntsm", {})
    paper_eps = ("fafe+nftsm(paper eps=0.1)", "fafe", "nftsm", {"epsilon": 0.1})
    variants = run_comparison(sc, OBSERVERS, CONTROLLERS, seed, extra=[same, paper_eps])
    by = {v.label: v for v in variants}
    nf = by["fafe+nftsm"]
    if not np.allclose(nf.result.x, res.x, equal_nan=True):
        yield "warning: the compare run of fafe+nftsm differs from the paper run"
    from .io import atomic_write_text

    atomic_write_text(tmp / "comparison.csv", comparison_csv(variants))
    atomic_write_text(tmp / "comparison.md",
                      comparison_md(variants, title="Section 4 comparison (paper scenario)"))
    fig = tmp / "figures"
    conv = by["conventional+nftsm"]
    ref = by["fafe+ntsm"]
    lab_nf = "NFTSM (ours, FAFE)"
    lab_ref = f"NTSM, stand-in for [43] ({ref.tuning})"
    save(fig_modes([(f"seed {seed}", nf.result, 0)], title="Fig. 5: system mode r(t)"),
         fig / "fig5_modes.png")
    save(fig_estimates([("FAFE (ours)", nf.result, 0), ("conventional [42]", conv.result, 0)],
                       title="Fig. 6: faults/disturbance g and estimates ĝ, FAFE vs "
                             "conventional [42]"), fig / "fig6_fault_estimates.png")
    save(fig_states([(lab_nf, nf.result, 0)], "x1", "Fig. 7: attitude angles, NFTSM"),
         fig / "fig7_attitude.png")
    save(fig_states([(lab_nf, nf.result, 0)], "x2", "Fig. 8: angular rates, NFTSM"),
         fig / "fig8_rates.png")
    # the stand-in drawn last (on top): the two nearly coincide under equal-bandwidth tuning
    s910 = [(lab_nf + " for reference", nf.result, 0), (lab_ref, ref.result, 0)]
    save(fig_states(s910, "x1", "Fig. 9: attitude angles, comparison controller ([43] stand-in)"),
         fig / "fig9_attitude_ref43.png")
    save(fig_states(s910, "x2", "Fig. 10: angular rates, comparison controller ([43] stand-in)"),
         fig / "fig10_rates_ref43.png")
    yield f"comparison: {len(variants)} variants on one mode path -> comparison.csv, figures/"
    claims = evaluate_claims({v.label: v.metrics for v in variants}, seed,
                             same_gains=same[0])
    note = ("The paper does not say which controller its ref. [43] is; we use the "
            "nonsingular terminal sliding mode (NTSM: the NFTSM without its fast term "
            "k1^-1 sig(z1)^gamma), the closest law that isolates the paper's contribution, "
            "tuned by the equal-secant-bandwidth rule; `fafe+ntsm(same gains)` keeps the "
            "NFTSM's k2 instead. " + _rule_text(variants))
    pe, d = by[paper_eps[0]].metrics, nf.metrics
    note += ("\n\nFinding, the paper's epsilon = 0.1 (1/s): with it the NFTSM (FAFE) settles "
             f"(worst axis, band {d['settle_band']:g} rad) in {_s(pe['settle_max'])} with "
             f"max |z1_a| over the last 70 % = {_s(pe['z1_late_max'], 'rad')} and IAE "
             f"{pe['iae']:.4g} rad s, against {_s(d['settle_max'])}, "
             f"{_s(d['z1_late_max'], 'rad')} and {d['iae']:.4g} rad s with the default "
             f"epsilon = {nf.scenario.controller.epsilon:g}: the reaching time constant "
             "1/epsilon = 10 s is as long as the whole horizon.")

    fe, es = nf.result.metrics(), by["eso+nftsm"].result.metrics()
    note += ("\n\nFinding, what FAFE's accurate estimate costs: the extended-state observer "
             "designed for zeta = 0 (`eso`) against FAFE (both with NFTSM), over the last 70 %: "
             f"RMS ||x - xhat|| {es['state_estimation_error']['rms_last70']:.4g} vs "
             f"{fe['state_estimation_error']['rms_last70']:.4g}, RMS ||g - ghat|| "
             f"{es['fault_estimation_error']['rms_last70']:.4g} vs "
             f"{fe['fault_estimation_error']['rms_last70']:.4g} N m, max |z1_a| "
             f"{_s(by['eso+nftsm'].metrics['z1_late_max'], 'rad')} vs "
             f"{_s(d['z1_late_max'], 'rad')}. FAFE (zeta = 1) estimates g better but moves "
             "the lag into the rate estimates; the closed loop uses both (docs/DECISIONS.md).")
    atomic_write_text(tmp / "summary.md", summary_md(claims, seed, extra=note))
    for c in claims:
        yield f"claim: {c.verdict}: {c.quote[:60]}..."
