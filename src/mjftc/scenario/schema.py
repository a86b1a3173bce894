"""Scenario files (TOML) -> validated :class:`Scenario` objects. The only module that reads them.

A scenario is validated once here (types, shapes, ranges, unknown keys) and once more when
its numerical objects are built (:mod:`mjftc.scenario.assemble`: generator, matrices,
expressions); every error is a :class:`~mjftc.errors.ScenarioError` whose one-line message
names the field, the value and the fix. ``dump_scenario`` writes every default out, so a
resolved scenario file repeats a run exactly.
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
from pydantic import (
    BaseModel,
    Field,
    SerializeAsAny,
    ValidationError,
    field_validator,
    model_validator,
)

from ..components import Registry, Strict, finite_entries
from ..control import CONTROLLERS, ControllerParams
from ..errors import ScenarioError
from ..estimation.fafe import OBSERVERS, ObserverParams
from ..io import parse_input, read_input_text
from ..model.mode_information import ModeInformation
from ..model.plants import PLANTS, PlantParams
from ..model.sensors import Sensors

__all__ = ["Scenario", "load_scenario_file", "packaged_scenarios", "resolve_scenario",
           "dump_scenario", "scenario_hash"]

Matrix = list[list[float]]


class Markov(Strict):
    """The mode process: generator Pi (row i = from mode i, rows sum to 0), eq. (52).

    An entry may be ``"?"`` (a rate that is not known, the diagonal too;
    :mod:`mjftc.model.partial_rates`): ``design`` and ``verify`` then hold for every
    admissible completion; commands that sample mode paths refuse it.
    """

    generator: list[list[float | Literal["?"]]] = Field(default_factory=lambda: [
        [-0.36, 0.16, 0.16, 0.04], [0.64, -0.84, 0.16, 0.04],
        [0.64, 0.16, -0.84, 0.04], [0.64, 0.16, 0.16, -0.96]])
    initial_mode: int = Field(1, description="1-based")

    @field_validator("generator", mode="before")
    @classmethod
    def _unknown_only(cls, v):
        """"?" is the one string a generator entry may be (not "0.5": write numbers)."""
        for i, row in enumerate(v if isinstance(v, list) else []):
            for j, x in enumerate(row if isinstance(row, list) else []):
                if isinstance(x, str) and x != "?":
                    raise ValueError(f"entry [{i + 1}][{j + 1}] = {x!r}: a rate is a number, "
                                     "or \"?\" when it is not known")
                if isinstance(x, bool):
                    raise ValueError(f"entry [{i + 1}][{j + 1}] = {x!r}: a rate is a number")
        return v

    @field_validator("generator")
    @classmethod
    def _fin(cls, v):
        return finite_entries(v, "markov.generator")


class Initial(Strict):
    """Initial state of plant and observer (Section 4: attitude 0.2, -0.2, 0.5 rad; rates 0)."""

    x: list[float] = Field(default_factory=lambda: [0.2, -0.2, 0.5, 0.0, 0.0, 0.0])
    xhat: list[float] | None = Field(None, description="default: zeros")
    ghat: list[float] | None = Field(None, description="default: zeros")


class Reference(Strict):
    """Constant set-point x_d for x1 (eq. (30)); default the origin."""

    x1: list[float] | None = None


class Simulation(Strict):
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


class Distribution(Strict):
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


class Randomize(Strict):
    """What varies between Monte Carlo runs (beyond the mode path, which always does).

    ``initial_mode``: ``"fixed"`` (markov.initial_mode), ``"stationary"`` or a list of
    probabilities. ``x0_spread``: half-widths of a uniform perturbation of ``initial.x``.
    ``parameters``: distributions of the named ``[parameters]`` used in signal expressions.
    """

    initial_mode: Literal["fixed", "stationary"] | list[float] = "fixed"
    x0_spread: list[float] | None = None
    parameters: dict[str, Distribution] = Field(default_factory=dict)


class Scenario(Strict):
    """A whole scenario: plant, modes, signals, observer, controller, simulation."""

    name: str = "unnamed"
    description: str = ""
    plant: SerializeAsAny[PlantParams] = Field(default_factory=lambda: PLANTS.validate({}))
    markov: Markov = Field(default_factory=Markov)
    parameters: dict[str, float] = Field(default_factory=dict)
    signals: dict[str, Any] = Field(default_factory=dict)
    channels: dict[str, list[Any]] = Field(default_factory=dict)
    initial: Initial = Field(default_factory=Initial)
    reference: Reference = Field(default_factory=Reference)
    observer: SerializeAsAny[ObserverParams] = Field(
        default_factory=lambda: OBSERVERS.validate({}))
    controller: SerializeAsAny[ControllerParams] = Field(
        default_factory=lambda: CONTROLLERS.validate({}))
    simulation: Simulation = Field(default_factory=Simulation)
    randomize: Randomize = Field(default_factory=Randomize)
    sensors: Sensors = Field(default_factory=Sensors)
    mode_information: ModeInformation = Field(default_factory=ModeInformation)
    #: directory relative paths in the file are resolved against (not written out)
    base_dir: str | None = Field(None, exclude=True)

    @field_validator("plant", "observer", "controller", mode="before")
    @classmethod
    def _component(cls, v, info):
        """The section of the component its ``kind`` / ``law`` names (the registries)."""
        return SECTIONS[info.field_name].validate(v)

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

    @model_validator(mode="after")
    def _delay_within_horizon(self):
        d, h = self.mode_information.delay, self.simulation.horizon
        if d > h:
            raise ValueError(f"mode_information.delay = {d} s is longer than the horizon "
                             f"{h} s: no switch would ever reach the flight computer; give "
                             "0 <= delay <= simulation.horizon (or kind = 'unknown')")
        return self

    def resolve_path(self, p: str) -> Path:
        path = Path(p)
        if not path.is_absolute() and self.base_dir:
            path = Path(self.base_dir) / path
        return path


#: the sections whose model a registry picks, by the section's name
SECTIONS: dict[str, Registry] = {"plant": PLANTS, "observer": OBSERVERS, "controller": CONTROLLERS}


# --------------------------------------------------------------------------- errors
#: pydantic's names of the members of a union in an error's location (not fields)
_UNION_TAGS = ("float", "int", "str", "bool")
_UNION_PREFIXES = ("literal[", "function-", "list[", "dict[", "union[", "tagged-union[")


def _loc(loc) -> str:
    parts = []
    for x in loc:
        if isinstance(x, str) and (x in _UNION_TAGS or x.startswith(_UNION_PREFIXES)):
            continue  # `generator[0][1].float`: the member of `float | Literal["?"]`
        if isinstance(x, int):
            parts[-1:] = [f"{parts[-1]}[{x}]"] if parts else [f"[{x}]"]
        else:
            parts.append(str(x))
    return ".".join(parts)


def _model_at(loc, data=None) -> type[BaseModel] | None:
    """The model of the section at ``loc``; a registry's section by its ``kind`` / ``law``
    in ``data`` (the input being validated, when known)."""
    model: Any = Scenario
    for x in loc:
        if isinstance(x, int) or not (isinstance(model, type) and issubclass(model, BaseModel)):
            return None
        if model is Scenario and x in SECTIONS:
            reg = SECTIONS[x]
            sec = data.get(x) if isinstance(data, dict) else None
            name = sec.get(reg.key, reg.default) if isinstance(sec, dict) else reg.default
            model = reg.get(name).Params if name in reg else None
            continue
        f = model.model_fields.get(x)
        if f is None:
            return None
        ann = f.annotation
        model = ann if isinstance(ann, type) and issubclass(ann, BaseModel) else None
    return model


def _owners(section: str, key: str) -> list[str]:
    """The components of a registry section whose parameters have the field ``key``."""
    reg = SECTIONS[section]
    return [nm for nm in reg.names() if key in reg.get(nm).Params.model_fields]


def _unknown_key(loc, where: str, source: str, data) -> ScenarioError:
    parent = _model_at(loc[:-1], data)
    key = str(loc[-1])
    hint = ""
    if parent is not None:
        names = [n for n in parent.model_fields if n != "base_dir"]
        near = difflib.get_close_matches(key, names, n=1, cutoff=0.5)
        owners = _owners(loc[0], key) if len(loc) == 2 and loc[0] in SECTIONS else []
        if owners:
            reg = SECTIONS[loc[0]]
            hint = (f"; {key!r} belongs to {reg.key} = {' or '.join(map(repr, owners))}, not "
                    f"{reg.key} = {parent.model_fields[reg.key].default!r}; valid keys here: "
                    f"{', '.join(names)}")
        else:
            hint = (f"; did you mean {near[0]!r}?" if near
                    else f"; valid keys here: {', '.join(names)}")
    return ScenarioError(f"{source}: unknown key {where!r}{hint}")


def _one_line(exc: ValidationError, source: str, data=None) -> ScenarioError:
    err = exc.errors()[0]
    loc = err["loc"]
    where = _loc(loc)
    if err["type"] == "extra_forbidden":
        return _unknown_key(loc, where, source, data)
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
        raise _one_line(exc, source, data) from None
    sc.base_dir = base_dir
    return sc


def load_scenario_file(path: str | Path) -> Scenario:
    """Parse and schema-validate a TOML scenario file."""
    path = Path(path)
    try:
        text = read_input_text(path, "scenario file", ScenarioError)
    except FileNotFoundError:
        raise ScenarioError(f"scenario file {str(path)!r} not found; give a TOML path or a "
                            "packaged name ('mjftc scenarios' lists them)") from None
    data = parse_input(text, tomllib.loads, path, "scenario file", ScenarioError,
                       (tomllib.TOMLDecodeError,), "TOML")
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
