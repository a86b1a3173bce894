"""A small on-disk cache of designed gains, keyed by what the design depends on, and
:func:`design_cached`, which decides from a scenario which design to run and caches it.

Designs are deterministic functions of the plant, the mode generator, the observer section
and the sample rate; re-computing them costs little but importing their tools can cost a
second per process (scipy.signal, cvxpy). Entries live in ``$MJFTC_CACHE`` or
``~/.cache/mjftc/gains/``, are written atomically, and a damaged entry is ignored. The design
layer (:mod:`mjftc.design`) only computes; the files are kept here.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

from ..estimation.gains import ObserverGains, gains_from_json

__all__ = ["design_key", "cache_get", "cache_put", "cache_dir", "design_cached", "LMI_DESIGNS",
           "design_for", "detector_of"]

VERSION = 1

#: the values of observer.design that :func:`design_for` solves LMIs for
LMI_DESIGNS = ("lmi", "lmi-mode-independent", "lmi-asynchronous")


def cache_dir() -> Path:
    return Path(os.environ.get("MJFTC_CACHE") or Path.home() / ".cache" / "mjftc" / "gains")


def design_key(scenario, method: str, extra: dict | None = None) -> str:
    """Hash of the scenario sections a design depends on (and of ``extra``)."""
    d = scenario.model_dump(mode="json", include={"plant", "markov", "observer"})
    d["control_rate"] = scenario.simulation.control_rate
    d["method"], d["version"], d["extra"] = method, VERSION, extra or {}
    blob = json.dumps(d, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()[:32]


def cache_get(key: str, system) -> ObserverGains | None:
    path = cache_dir() / f"{key}.json"
    try:
        g = gains_from_json(json.loads(path.read_text()))
        g.check_fits(system)
        return g
    except Exception:  # missing or damaged entry: recompute
        return None


def cache_put(key: str, gains: ObserverGains) -> None:
    from ..io import atomic_write_text

    try:
        atomic_write_text(cache_dir() / f"{key}.json", json.dumps(gains.to_json()))
    except OSError:
        pass  # a read-only home is no reason to fail a design


def design_cached(scenario, system) -> ObserverGains:
    """:func:`mjftc.design.lmi.design_lmi` with the scenario's observer settings, cached on
    disk.

    The key hashes the scenario's plant, markov and observer sections (and Ts); a cached
    file is loaded and re-certified before use, and redesigned if it fails.
    """
    from ..design.certify import certify
    from ..design.lmi import CACHE_VERSION

    Ts = 1.0 / scenario.simulation.control_rate
    key = design_key(scenario, scenario.observer.design, {"v": CACHE_VERSION})
    g = cache_get(key, system)
    if g is not None:
        if scenario.observer.design == "lmi-asynchronous":
            from ..design.asynchronous import certify_asynchronous

            if certify_asynchronous(system, g, detector_of(scenario)).certified:
                return g
        elif certify(system, g, Ts=Ts).certified:
            return g
    g = design_for(scenario, system)
    cache_put(key, g)
    return g


def design_for(scenario, system, rates=None, **overrides):
    """The LMI design ``observer.design`` names (``"lmi"`` for any other value), with the
    scenario's observer settings; ``overrides`` replace design_lmi's keywords (the CLI's
    --solver, --margin, ...)."""
    from ..design.lmi import design_lmi

    ob = scenario.observer
    kw = dict(zeta=ob.zeta, Lambda_scale=ob.lmi_lambda, margin=ob.lmi_margin,
              decay=ob.lmi_decay, max_decay=ob.lmi_max_decay and not ob.lmi_decay,
              Ts=1.0 / scenario.simulation.control_rate, rates=rates,
              mode_independent=ob.design == "lmi-mode-independent")
    kw.update(overrides)
    if ob.design == "lmi-asynchronous":
        from ..design.asynchronous import design_asynchronous

        if rates is not None:
            from ..errors import ScenarioError

            raise ScenarioError("observer.design = 'lmi-asynchronous' with '?' rates in "
                                "markov.generator: not supported (the detector's joint "
                                "chain needs every rate); give numbers, or use 'lmi'")
        for k in ("rates", "mode_independent"):
            kw.pop(k)
        return design_asynchronous(system, detector_of(scenario), **kw)
    return design_lmi(system, **kw)


def detector_of(scenario, delay: float | None = None, false_alarm: float | None = None):
    """The :class:`~mjftc.model.detector.DetectorModel` of a scenario: ``delay`` or
    observer.detector_delay or, for mode_information kind 'delayed', its delay as the mean;
    ScenarioError (one line) when none is given."""
    from ..errors import ScenarioError
    from ..model.detector import DetectorModel

    ob, mi = scenario.observer, scenario.mode_information
    tau = delay if delay is not None else getattr(ob, "detector_delay", None)
    if tau is None and mi.kind == "delayed" and mi.delay > 0:
        tau = mi.delay
    if tau is None:
        raise ScenarioError("observer.detector_delay: not given; the asynchronous design and "
                            "certificate need the detector's mean delay tau_d (s): set it, or "
                            "mode_information kind = 'delayed' with delay > 0")
    fa = false_alarm if false_alarm is not None else getattr(ob, "detector_false_alarm", 0.0)
    return DetectorModel(float(tau), float(fa), field="observer.detector_delay")
