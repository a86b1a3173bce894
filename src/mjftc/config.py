"""Scenario files (TOML) -> validated :class:`Scenario` objects. The only module that reads them.

A scenario is validated once here (types, shapes, ranges, unknown keys) and once more when
its numerical objects are built (:mod:`mjftc.setup`: generator, matrices, expressions); every
error is a :class:`~mjftc.errors.ScenarioError` whose one-line message names the field, the
value and the fix. ``dump_scenario`` writes every default out, so a resolved scenario file
repeats a run exactly.
"""

from __future__ import annotations

import difflib
import hashlib
import json
import math
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import tomli_w
import tomllib
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from .errors import ScenarioError

__all__ = ["Scenario", "load_scenario_file", "packaged_scenarios", "resolve_scenario",
           "dump_scenario", "scenario_hash"]

Matrix = list[list[float]]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_assignment=True)


def _finite(v, where):
    def walk(x):
        if isinstance(x, list):
            for y in x:
                walk(y)
        elif isinstance(x, float) and not math.isfinite(x):
            raise ValueError(f"non-finite entry {x!r} in {where}; every entry must be finite")
    walk(v)
    return v


class Plant(_Strict):
    """The plant: the packaged quadrotor (``kind = "quadrotor"``) or any MJS by its matrices.

    For ``kind = "matrices"``, ``A``, ``B``, ``C``, ``F`` are each one matrix for all modes or
    a list of one matrix per mode.
    """

    kind: Literal["quadrotor", "matrices"] = "quadrotor"
    # quadrotor (Table 1, eq. (13))
    measure: Literal["angles_and_rates", "angles"] = "angles_and_rates"
    mass: float = Field(1.121, gt=0, description="kg, Table 1")
    gravity: float = Field(9.80, gt=0, description="m/s^2, Table 1")
    Ix: float = Field(0.010, gt=0, description="kg m^2, Table 1")
    Iy: float = Field(0.008, gt=0, description="kg m^2, Table 1")
    Iz: float = Field(0.015, gt=0, description="kg m^2, Table 1")
    effectiveness: Matrix = Field(
        default_factory=lambda: [[1.0, 1.0, 1.0], [0.5, 1.0, 1.0], [1.0, 0.5, 1.0],
                                 [0.5, 0.5, 1.0]],
        description="per mode, actuator effectiveness on roll, pitch, yaw (NOTES item 1)")
    # generic matrices
    states: list[str] | None = None
    units: list[str] | None = None
    A: list | None = None
    B: list | None = None
    C: list | None = None
    F: list | None = None

    @field_validator("effectiveness", "A", "B", "C", "F")
    @classmethod
    def _fin(cls, v, info):
        return _finite(v, f"plant.{info.field_name}")

    @model_validator(mode="after")
    def _kind(self):
        if self.kind == "matrices":
            missing = [k for k in ("A", "B", "C", "F") if getattr(self, k) is None]
            if missing:
                raise ValueError(f"kind = 'matrices' needs {', '.join(missing)}")
        return self


class Markov(_Strict):
    """The mode process: generator Pi (row i = from mode i, rows sum to 0), eq. (52)."""

    generator: Matrix = Field(default_factory=lambda: [
        [-0.36, 0.16, 0.16, 0.04], [0.64, -0.84, 0.16, 0.04],
        [0.64, 0.16, -0.84, 0.04], [0.64, 0.16, 0.16, -0.96]])
    initial_mode: int = Field(1, description="1-based")

    @field_validator("generator")
    @classmethod
    def _fin(cls, v):
        return _finite(v, "markov.generator")


class Initial(_Strict):
    """Initial state of plant and observer (Section 4: attitude 0.2, -0.2, 0.5 rad; rates 0)."""

    x: list[float] = Field(default_factory=lambda: [0.2, -0.2, 0.5, 0.0, 0.0, 0.0])
    xhat: list[float] | None = Field(None, description="default: zeros")
    ghat: list[float] | None = Field(None, description="default: zeros")


class Reference(_Strict):
    """Constant set-point x_d for x1 (eq. (30)); default the origin."""

    x1: list[float] | None = None


class Observer(_Strict):
    """Adaptive observer (26) with the FAFE law (28).

    ``design``: ``"poles"`` (extended-state pole placement, see
    :mod:`mjftc.design.poles`), ``"lmi"`` (Theorem 1) or ``"file"`` (``gains_file``).
    ``law = "conventional"`` runs the conventional adaptive law of the paper's ref. [42] the
    way the paper compares it: the gains designed for this ``zeta`` (same L_i, T_i, Lambda)
    with zeta set to 0. For a conventional observer designed as such, use ``law = "fafe"``
    with ``zeta = 0``.
    """

    law: Literal["fafe", "conventional"] = "fafe"
    zeta: float = Field(1.0, ge=0, description="s, FAFE derivative weight (Section 4: 1)")
    design: Literal["poles", "lmi", "file"] = "poles"
    gains_file: str | None = None
    poles: list[float] | None = Field(None, description="1/s, n + r augmented error poles")
    Lambda: float = Field(1.0, gt=0, description="scale of Lambda = Lambda * I")
    lmi_margin: float = Field(1e-3, ge=0)
    lmi_decay: float = Field(0.0, ge=0, description="1/s")
    lmi_max_decay: bool = Field(True, description="design = 'lmi': maximise the decay rate")
    lmi_lambda: float = Field(1000.0, gt=0, description="design = 'lmi': fastest fault-channel "
                              "rate Lambda_scale (1/s) that sets Lambda (design/lmi.py)")

    @model_validator(mode="after")
    def _file(self):
        if self.design == "file" and not self.gains_file:
            raise ValueError("design = 'file' needs gains_file = 'path/to/gains.json'")
        if self.poles is not None and any((not math.isfinite(p)) or p >= 0 for p in self.poles):
            raise ValueError(f"poles = {self.poles}: every pole must be a finite negative "
                             "number (1/s)")
        return self


class Controller(_Strict):
    """Sliding-mode controller: NFTSM (32)-(37) and the baselines.

    ``law``: ``nftsm`` (ours), ``ntsm`` (no fast term), ``smc`` (linear surface),
    ``pd``. See :mod:`mjftc.control.laws` for the equations and the bounded form used.
    """

    law: Literal["nftsm", "ntsm", "smc", "pd"] = "nftsm"
    p: int = 7
    q: int = 5
    gamma: float = 2.0
    k1: list[float] | float = Field(1.0, description="kappa_1, per axis")
    k2: list[float] | float = Field(20.0, description="kappa_2, per axis")
    epsilon: float = Field(30.0, ge=0, description="1/s, reaching rate of s (paper: 0.1)")
    chi: float = Field(0.0, ge=0, description="1/s, virtual-control gain of eq. (30)")
    eta: float = Field(0.0, ge=0, description="rad/s^2, switching gain (0: off, as the paper)")
    boundary_layer: float = Field(0.05, gt=0, description="rad, width phi of sat(s/phi)")
    z2_floor: float = Field(0.01, gt=0, description="rad/s, regularisation of |z2|^(1-p/q)")
    c: float = Field(5.0, gt=0, description="1/s, slope of the linear SMC surface")
    kp: float = Field(25.0, gt=0, description="1/s^2, PD proportional gain")
    kd: float = Field(10.0, gt=0, description="1/s, PD derivative gain")

    @model_validator(mode="after")
    def _exponents(self):
        p, q = self.p, self.q
        if p <= 0 or q <= 0 or p % 2 == 0 or q % 2 == 0 or not (1 < p / q < 2):
            raise ValueError(f"p = {p}, q = {q}: p and q must be positive odd integers with "
                             "1 < p/q < 2 (e.g. p = 7, q = 5)")
        if not self.gamma > p / q:
            raise ValueError(f"gamma = {self.gamma}: must exceed p/q = {p / q:.4g} (Lemma 3)")
        for name in ("k1", "k2"):
            v = getattr(self, name)
            vals = v if isinstance(v, list) else [v]
            if any((not math.isfinite(x)) or x <= 0 for x in vals):
                raise ValueError(f"{name} = {v}: gains must be finite and > 0")
        return self


class Simulation(_Strict):
    """Sampled-data simulation settings."""

    horizon: float = Field(10.0, description="s")
    control_rate: float = Field(1000.0, description="Hz, observer and controller update")
    substeps: int = Field(1, description="RK4 steps per control interval")
    seed: int = Field(1, ge=0)
    divergence_bound: float = Field(1e6, gt=0, description="any |state| beyond it diverges")
    settle_band: float = Field(0.02, gt=0, description="band for settling times (state units)")

    @model_validator(mode="after")
    def _pos(self):
        for name in ("horizon", "control_rate", "substeps"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} = {v!r}: must be > 0")
        return self


class Distribution(_Strict):
    """A per-run random draw: uniform(low, high), normal(mean, std) or choice(values)."""

    dist: Literal["uniform", "normal", "choice"] = "uniform"
    low: float | None = None
    high: float | None = None
    mean: float | None = None
    std: float | None = None
    values: list[float] | None = None

    @model_validator(mode="after")
    def _args(self):
        need = {"uniform": ("low", "high"), "normal": ("mean", "std"), "choice": ("values",)}
        miss = [k for k in need[self.dist] if getattr(self, k) is None]
        if miss:
            raise ValueError(f"dist = '{self.dist}' needs {', '.join(miss)}")
        if self.dist == "uniform" and not self.low <= self.high:
            raise ValueError(f"low = {self.low} > high = {self.high}")
        if self.dist == "normal" and self.std < 0:
            raise ValueError(f"std = {self.std} < 0")
        return self


class Randomize(_Strict):
    """What varies between Monte Carlo runs (beyond the mode path, which always does).

    ``initial_mode``: ``"fixed"`` (markov.initial_mode), ``"stationary"`` or a list of
    probabilities. ``x0_spread``: half-widths of a uniform perturbation of ``initial.x``.
    ``parameters``: distributions of the named ``[parameters]`` used in signal expressions.
    """

    initial_mode: Literal["fixed", "stationary"] | list[float] = "fixed"
    x0_spread: list[float] | None = None
    parameters: dict[str, Distribution] = Field(default_factory=dict)


class Scenario(_Strict):
    """A whole scenario: plant, modes, signals, observer, controller, simulation."""

    name: str = "unnamed"
    description: str = ""
    plant: Plant = Field(default_factory=Plant)
    markov: Markov = Field(default_factory=Markov)
    parameters: dict[str, float] = Field(default_factory=dict)
    signals: dict[str, Any] = Field(default_factory=dict)
    channels: dict[str, list[Any]] = Field(default_factory=dict)
    initial: Initial = Field(default_factory=Initial)
    reference: Reference = Field(default_factory=Reference)
    observer: Observer = Field(default_factory=Observer)
    controller: Controller = Field(default_factory=Controller)
    simulation: Simulation = Field(default_factory=Simulation)
    randomize: Randomize = Field(default_factory=Randomize)
    #: directory relative paths in the file are resolved against (not written out)
    base_dir: str | None = Field(None, exclude=True)

    @field_validator("channels")
    @classmethod
    def _channels(cls, v):
        for k in v:
            if k not in ("g", "f"):
                near = difflib.get_close_matches(k, ["g", "f"], n=1)
                raise ValueError(f"unknown channel {k!r}"
                                 + (f"; did you mean {near[0]!r}?" if near else "")
                                 + " (channels are 'g', the fault/disturbance vector, and 'f', "
                                 "the known nonlinearity in the input channel)")
        return v

    def resolve_path(self, p: str) -> Path:
        path = Path(p)
        if not path.is_absolute() and self.base_dir:
            path = Path(self.base_dir) / path
        return path


# --------------------------------------------------------------------------- errors
def _loc(loc) -> str:
    parts = []
    for x in loc:
        if isinstance(x, int):
            parts[-1:] = [f"{parts[-1]}[{x}]"] if parts else [f"[{x}]"]
        else:
            parts.append(str(x))
    return ".".join(parts)


def _model_at(loc) -> type[BaseModel] | None:
    model: Any = Scenario
    for x in loc:
        if isinstance(x, int) or not (isinstance(model, type) and issubclass(model, BaseModel)):
            return None
        f = model.model_fields.get(x)
        if f is None:
            return None
        ann = f.annotation
        model = ann if isinstance(ann, type) and issubclass(ann, BaseModel) else None
    return model


def _one_line(exc: ValidationError, source: str) -> ScenarioError:
    err = exc.errors()[0]
    loc = err["loc"]
    where = _loc(loc)
    if err["type"] == "extra_forbidden":
        parent = _model_at(loc[:-1])
        key = str(loc[-1])
        hint = ""
        if parent is not None:
            names = [n for n in parent.model_fields if n != "base_dir"]
            near = difflib.get_close_matches(key, names, n=1, cutoff=0.5)
            hint = (f"; did you mean {near[0]!r}?" if near
                    else f"; valid keys here: {', '.join(names)}")
        return ScenarioError(f"{source}: unknown key {where!r}{hint}")
    msg = err["msg"]
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, "):]
    val = err.get("input")
    shown = "" if isinstance(val, dict) else f" (got {val!r})"
    if len(shown) > 80:
        shown = shown[:77] + "...)"
    return ScenarioError(f"{source}: {where or 'scenario'}: {msg}{shown}")


# --------------------------------------------------------------------------- loading
def packaged_scenarios() -> dict[str, str]:
    """Names and descriptions of the scenarios shipped with mjftc."""
    out = {}
    for entry in sorted(resources.files("mjftc.scenarios").iterdir(), key=lambda e: e.name):
        if entry.name.endswith(".toml"):
            data = tomllib.loads(entry.read_text())
            out[entry.name[:-5]] = data.get("description", "")
    return out


def scenario_from_dict(data: dict, source: str, base_dir: str | None = None) -> Scenario:
    try:
        sc = Scenario.model_validate(data)
    except ValidationError as exc:
        raise _one_line(exc, source) from None
    sc.base_dir = base_dir
    return sc


def load_scenario_file(path: str | Path) -> Scenario:
    """Parse and schema-validate a TOML scenario file."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ScenarioError(f"scenario file {str(path)!r} not found; give a TOML path or a "
                            "packaged name ('mjftc scenarios' lists them)") from None
    except (IsADirectoryError, PermissionError, OSError) as exc:
        raise ScenarioError(f"scenario file {str(path)!r} cannot be read ({exc})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: invalid TOML ({exc}); check the syntax there") from None
    return scenario_from_dict(data, str(path), base_dir=str(path.parent.resolve()))


def resolve_scenario(name_or_path: str | Path) -> Scenario:
    """A TOML path, or the name of a packaged scenario."""
    s = str(name_or_path)
    if s.endswith(".toml") or Path(s).exists():
        return load_scenario_file(s)
    names = packaged_scenarios()
    if s not in names:
        near = difflib.get_close_matches(s, list(names), n=1)
        hint = f"did you mean {near[0]!r}? " if near else ""
        raise ScenarioError(f"unknown scenario {s!r}: not a file and not a packaged scenario; "
                            f"{hint}packaged: {', '.join(names)}")
    entry = resources.files("mjftc.scenarios") / f"{s}.toml"
    return scenario_from_dict(tomllib.loads(entry.read_text()), f"scenario {s!r}")


def _drop_none(obj):
    if isinstance(obj, dict):
        return {k: _drop_none(v) for k, v in obj.items() if v is not None}
    if isinstance(obj, list):
        return [_drop_none(v) for v in obj]
    return obj


def scenario_dict(sc: Scenario) -> dict:
    """Every field, defaults written out (``None`` means "unset" and is omitted)."""
    return _drop_none(sc.model_dump(mode="json", exclude={"base_dir"}))


def dump_scenario(sc: Scenario) -> str:
    """TOML text of the fully resolved scenario."""
    return tomli_w.dumps(scenario_dict(sc))


def scenario_hash(sc: Scenario) -> str:
    """SHA-256 of the canonical JSON of the resolved scenario (seed included)."""
    blob = json.dumps(scenario_dict(sc), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()
