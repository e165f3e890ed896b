"""The parameters panel's data: every key from the typed config (never a second list), checked as ``--set`` is.

Edits arrive as text (what the user typed) and go through the same
:func:`rtkdr.core.config.parse_override` and ``Params.with_overrides`` as
``rtkdr run --set``, so an edit the CLI refuses is refused here with the
same message naming the key.
"""

from __future__ import annotations

import tomllib
from typing import Any

from rtkdr.core.config import SECTIONS, ConfigError, Params, parse_override
from rtkdr.core.ranges import RANGES

MAX_VALUE_CHARS = 1000  # an edit's text; the longest real one is a proj string of a few hundred characters


def toml_text(value: Any) -> str:
    """A value as the user would type it after ``--set key=`` (a TOML literal)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return value
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(toml_text(v) for v in value) + "]"
    return repr(value)


def section_doc(cls: type) -> str:
    """The first line of a config section's docstring ('' when it has none: dataclass's generated signature is no doc)."""
    doc = (cls.__doc__ or "").strip()
    if not doc or doc.startswith(cls.__name__ + "("):
        return ""
    return doc.splitlines()[0]


def params_listing(current: Params) -> list[dict[str, Any]]:
    """Sections in config order, each with its keys: value (current and default), unit, valid range, doc."""
    defaults = {k: v for k, v, _, _ in Params().rows()}
    out: dict[str, dict[str, Any]] = {}
    for key, value, unit, doc in current.rows():
        section = key.split(".", 1)[0]
        sec = out.setdefault(section, {"section": section, "doc": section_doc(type(getattr(current, section))), "keys": []})
        sec["keys"].append({
            "key": key, "value": toml_text(value), "default": toml_text(defaults[key]), "unit": unit,
            "range": RANGES.get(key, ""), "doc": doc, "changed": value != defaults[key],
        })
    return [out[s] for s in SECTIONS if s in out]


def parse_edits(edits: dict[str, str], source: str = "--set") -> dict[str, Any]:
    """{key: typed text} -> overrides, each checked against its key, type and range (ConfigError names the key)."""
    overrides: dict[str, Any] = {}
    for key, text in edits.items():
        if len(text) > MAX_VALUE_CHARS or len(key) > MAX_VALUE_CHARS:
            raise ConfigError(f"{source}: '{key[:80]}': a value of {len(text)} characters refused (at most {MAX_VALUE_CHARS})")
        try:
            k, value = parse_override(f"{key}={text}")
        except ConfigError:
            raise
        except (ValueError, RecursionError) as exc:  # TOML's int limit (4300 digits), nesting beyond the stack
            raise ConfigError(f"{source}: '{key}' = {text[:40]!r}...: not a value: {type(exc).__name__}: {str(exc)[:120]}") from None
        overrides[k] = value
    Params().with_overrides(overrides, source=source)  # every key, type and range, as --set
    check_projection(overrides, source=source)
    return overrides


def check_projection(overrides: dict[str, Any], lat0_deg: float = 0.0, lon0_deg: float = 0.0, source: str = "--set") -> None:
    """An edited ``projection.crs`` must name a projected CRS pyproj knows: refused here, at submission, not at the run.

    lat0/lon0: the drive's centre ('utm' picks its zone there); any point will do for the check of a name.
    """
    spec = overrides.get("projection.crs")
    if spec is None:
        return
    from rtkdr.io.projection import ProjectionError, crs_for_drive

    try:
        crs_for_drive(str(spec), lat0_deg, lon0_deg)
    except ProjectionError as exc:
        raise ConfigError(f"{source}: 'projection.crs': {exc}") from None


def diff_from_defaults(params: Params) -> list[dict[str, str]]:
    """The keys where ``params`` differs from the defaults."""
    defaults = {k: v for k, v, _, _ in Params().rows()}
    return [{"key": k, "default": toml_text(defaults[k]), "value": toml_text(v), "unit": u}
            for k, v, u, _ in params.rows() if v != defaults[k]]


def preset_toml(params: Params) -> str:
    """The keys that differ from the defaults as a parameter TOML (loadable with ``--params`` or the studio's load)."""
    import tomli_w

    defaults = {k: v for k, v, _, _ in Params().rows()}
    body: dict[str, dict[str, Any]] = {}
    for k, v, _, _ in params.rows():
        if v != defaults[k]:
            section, name = k.split(".", 1)
            body.setdefault(section, {})[name] = list(v) if isinstance(v, tuple) else v
    head = "# rtkdr parameters: the keys that differ from the defaults (rtkdr params --toml lists all)\n"
    return head + tomli_w.dumps(body)


def overrides_from_toml(text: str, source: str = "preset") -> dict[str, Any]:
    """A parameter TOML (any subset of keys) -> overrides, checked as ``--params`` is."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML: {exc}") from exc
    except (ValueError, RecursionError) as exc:  # an integer beyond 4300 digits; arrays/tables nested beyond the stack
        raise ConfigError(f"{source}: not a parameter file: {type(exc).__name__}: {str(exc)[:120]}") from None
    params = Params.from_dict(data, source=source)
    defaults = {k: v for k, v, _, _ in Params().rows()}
    return {k: v for k, v, _, _ in params.rows() if v != defaults[k]}
