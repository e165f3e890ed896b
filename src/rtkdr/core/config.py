"""All estimator parameters in one typed, frozen config.

Every field carries its unit in its name (``_m``, ``_s``, ``_mps``, ``_dps``,
``_deg``, ``_frac``) and a one-line description; values are written in those
edge units (degrees, deg/s) and the engine converts them to SI once, when it
is built. ``Params.from_toml`` loads a TOML file with the same sections;
``Params.with_overrides({"validation.max_error_m": 0.8})`` changes single keys;
``Params.describe()`` lists every key with value, unit and meaning. The
sections themselves (each parameter's name, default, meaning and checks) are
in :mod:`rtkdr.core.sections`, re-exported here.

Only the standard library is used here (tomllib), so the core still imports
with numpy alone.
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rtkdr.core.ranges import ORDER, order_errors, range_error
from rtkdr.core.sections import (  # noqa: F401  (re-exported: the sections are part of the config's API)
    SECTIONS,
    UNIT_SUFFIXES,
    ConfigError,
    DrConfig,
    DriftConfig,
    EkfConfig,
    ErrorConfig,
    FusionConfig,
    GnssConfig,
    GraphConfig,
    LatencyConfig,
    MonitorConfig,
    MountConfig,
    ProjectionConfig,
    ScaleConfig,
    SlopeConfig,
    StandstillConfig,
    ValidationConfig,
    VehicleConfig,
    _field_problems,
    _toml_value,
    unit_of,
)


@dataclass(frozen=True)
class Params:
    """Every estimator parameter, grouped by paper section (see each section's docs)."""

    vehicle: VehicleConfig = field(default_factory=VehicleConfig)
    slope: SlopeConfig = field(default_factory=SlopeConfig)
    dr: DrConfig = field(default_factory=DrConfig)
    gnss: GnssConfig = field(default_factory=GnssConfig)
    validation: ValidationConfig = field(default_factory=ValidationConfig)
    drift: DriftConfig = field(default_factory=DriftConfig)
    mount: MountConfig = field(default_factory=MountConfig)
    scale: ScaleConfig = field(default_factory=ScaleConfig)
    latency: LatencyConfig = field(default_factory=LatencyConfig)
    fusion: FusionConfig = field(default_factory=FusionConfig)
    ekf: EkfConfig = field(default_factory=EkfConfig)
    graph: GraphConfig = field(default_factory=GraphConfig)
    error: ErrorConfig = field(default_factory=ErrorConfig)
    standstill: StandstillConfig = field(default_factory=StandstillConfig)
    monitor: MonitorConfig = field(default_factory=MonitorConfig)
    projection: ProjectionConfig = field(default_factory=ProjectionConfig)

    def __post_init__(self) -> None:
        # every value of the right type, inside its documented range and in order (core/ranges.py),
        # however the Params was built: TOML, --set, with_overrides or Python. The sections have
        # checked their own fields when they were built; what is left is their type and the pairs.
        self._check(fields=False)

    def validate(self) -> "Params":
        """Self if every type, choice, range and order of core/ranges.py holds; else ConfigError naming every bad key."""
        self._check(fields=True)
        return self

    def _check(self, fields: bool) -> None:
        problems = []
        for name, cls in SECTIONS.items():
            obj = getattr(self, name)
            if type(obj) is not cls:
                problems.append(f"[{name}] must be a {cls.__name__}, got {type(obj).__name__}")
            elif fields:
                problems += _field_problems(name, obj)
        if not problems:
            problems = order_errors({key: getattr(getattr(self, key.split(".")[0]), key.split(".")[1])
                                     for pair in ORDER for key in pair})
        if problems:
            raise ConfigError("; ".join(problems) + " (rtkdr params lists every range)")

    # ---- building -------------------------------------------------------
    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "parameters") -> "Params":
        """Build from nested ``{section: {key: value}}`` (TOML layout); unknown keys are errors."""
        return cls().with_overrides(_flatten(data, source), source=source)

    @classmethod
    def from_toml(cls, path: str | Path) -> "Params":
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text())
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{path}: not valid TOML: {exc}") from exc
        except OSError as exc:
            raise ConfigError(f"{path}: cannot read: {exc.strerror}") from exc
        return cls.from_dict(data, source=str(path))

    def with_overrides(self, overrides: dict[str, Any], source: str = "--set") -> "Params":
        """A copy with dotted keys replaced, e.g. ``{"validation.max_error_m": 0.8}``."""
        sections = {name: getattr(self, name) for name in SECTIONS}
        for key, value in overrides.items():
            section, _, name = key.partition(".")
            if section not in SECTIONS or not name:
                raise ConfigError(f"{source}: unknown parameter '{key}' (sections: {', '.join(SECTIONS)})")
            current = sections[section]
            fields = {f.name: f for f in dataclasses.fields(current)}
            if name not in fields:
                raise ConfigError(
                    f"{source}: unknown parameter '{key}' (keys of [{section}]: {', '.join(fields)})"
                )
            coerced = _coerce(key, value, getattr(current, name), source)
            problem = range_error(key, coerced)
            if problem:
                raise ConfigError(f"{source}: {problem} (rtkdr params lists every range)")
            sections[section] = dataclasses.replace(current, **{name: coerced})
        try:
            return Params(**sections)
        except ConfigError as exc:  # a pair out of order: only the whole set can tell
            raise ConfigError(f"{source}: {exc}") from None

    # ---- showing --------------------------------------------------------
    def rows(self) -> list[tuple[str, Any, str, str]]:
        """(dotted key, value, unit, description) for every parameter."""
        out = []
        for section in SECTIONS:
            obj = getattr(self, section)
            for f in dataclasses.fields(obj):
                unit = f.metadata.get("unit") or unit_of(f.name)  # a density's or random walk's own unit, else the suffix's
                out.append((f"{section}.{f.name}", getattr(obj, f.name), unit, f.metadata.get("doc", "")))
        return out

    def describe(self) -> str:
        """Plain-text listing: key = value [unit]  # description."""
        return "\n".join(
            f"{key} = {_toml_value(value)}" + (f"  [{unit}]" if unit else "") + f"  # {doc}"
            for key, value, unit, doc in self.rows()
        )

    def to_dict(self) -> dict[str, dict[str, Any]]:
        return {s: {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(getattr(self, s)).items()} for s in SECTIONS}


def parse_override(text: str) -> tuple[str, Any]:
    """Parse ``key=value`` with a TOML literal value (bare words are strings)."""
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ConfigError(f"--set '{text}': expected key=value, e.g. validation.max_error_m=0.8")
    raw = raw.strip()
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key, value


def _flatten(data: dict[str, Any], source: str) -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for section, body in data.items():
        if not isinstance(body, dict):
            raise ConfigError(f"{source}: '{section}' must be a table like [{section}]")
        for key, value in body.items():
            flat[f"{section}.{key}"] = value
    return flat


def _coerce(key: str, value: Any, current: Any, source: str) -> Any:
    """Check the type against the default's and convert ints to floats where needed."""
    if isinstance(current, bool):
        if isinstance(value, bool):
            return value
    elif isinstance(current, int):
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif isinstance(current, float):
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
    elif isinstance(current, str):
        if isinstance(value, str):
            return value
    elif isinstance(current, tuple):
        if isinstance(value, (list, tuple)):
            return tuple(value)
    raise ConfigError(f"{source}: '{key}' must be {type(current).__name__} like {_toml_value(current)}, got {value!r}")
