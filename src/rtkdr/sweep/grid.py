"""Parameter grids: ``key=[v1,v2,...]`` axes, their cartesian product, seeded random draws.

Every value is checked and coerced through :meth:`Params.with_overrides` when
the grid is parsed, so a typo fails before any job runs and ``1`` and ``1.0``
for a float parameter are the same combination (and the same job id).
"""

from __future__ import annotations

import math
import random
import tomllib
from dataclasses import dataclass
from typing import Any

from rtkdr.core.config import ConfigError, Params

Combination = tuple[tuple[str, Any], ...]
"""One point of a grid: (dotted key, coerced value) pairs in the order the axes were given."""


@dataclass(frozen=True)
class GridAxis:
    key: str
    values: tuple[Any, ...]


def param_value(params: Params, key: str) -> Any:
    section, _, name = key.partition(".")
    return getattr(getattr(params, section), name)


def coerce_value(key: str, value: Any, source: str = "--grid") -> Any:
    """The value as the parameter holds it (int -> float for float keys, list -> tuple)."""
    return param_value(Params().with_overrides({key: value}, source=source), key)


def _literal(text: str) -> Any:
    """A TOML literal, or the bare text as a string (like ``--set``)."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def parse_grid(text: str) -> GridAxis:
    """``key=[v1,v2,...]`` (TOML values; bare words are strings; a single value is a one-value axis)."""
    key, sep, raw = text.partition("=")
    key, raw = key.strip(), raw.strip()
    if not sep or not key or not raw:
        raise ConfigError(f"--grid '{text}': expected key=[v1,v2,...], e.g. validation.max_error_m=[0.3,0.5,0.8]")
    try:
        parsed = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        if raw.startswith("[") and raw.endswith("]"):
            # bare words inside the brackets, e.g. projection.crs=[tm,utm]
            parsed = [_literal(item.strip()) for item in raw[1:-1].split(",") if item.strip()]
        else:
            parsed = raw
    values = parsed if isinstance(parsed, list) else [parsed]
    if not values:
        raise ConfigError(f"--grid '{text}': the list of values is empty")
    source = f"--grid {key}"
    try:
        coerced = tuple(coerce_value(key, v, source) for v in values)
    except ConfigError as exc:
        if _known(key) and isinstance(param_value(Params(), key), tuple):
            raise ConfigError(f"{exc} (a list-valued parameter takes a list of lists, e.g. {key}=[[4,5],[1,2,4,5]])") from None
        raise
    dupes = sorted({repr(v) for v in coerced if coerced.count(v) > 1})
    if dupes:
        raise ConfigError(f"--grid '{text}': repeated value(s) {', '.join(dupes)}")
    return GridAxis(key, coerced)


def _known(key: str) -> bool:
    try:
        param_value(Params(), key)
    except AttributeError:
        return False
    return True


def check_axes(axes: list[GridAxis]) -> None:
    keys = [a.key for a in axes]
    repeated = sorted({k for k in keys if keys.count(k) > 1})
    if repeated:
        raise ConfigError(f"--grid given more than once for {', '.join(repeated)}: put all values in one list")


def n_combinations(axes: list[GridAxis]) -> int:
    return math.prod(len(a.values) for a in axes) if axes else 0


def combination_at(axes: list[GridAxis], index: int) -> Combination:
    """The ``index``-th combination of the cartesian product (last axis varies fastest)."""
    out = []
    for axis in reversed(axes):
        index, i = divmod(index, len(axis.values))
        out.append((axis.key, axis.values[i]))
    return tuple(reversed(out))


def cartesian(axes: list[GridAxis]) -> list[Combination]:
    """Every combination, in ``itertools.product`` order."""
    return [combination_at(axes, i) for i in range(n_combinations(axes))]


def random_combinations(axes: list[GridAxis], n: int, seed: int) -> list[Combination]:
    """``n`` distinct combinations drawn with ``random.Random(seed)``, in product order.

    Indices are drawn from ``range(total)`` (no product is materialised, so
    huge grids are fine); when ``n`` is at least the number of combinations
    every combination is returned.
    """
    total = n_combinations(axes)
    if n < 1:
        raise ConfigError(f"--random {n}: must be at least 1")
    if n >= total:
        return cartesian(axes)
    picks = sorted(random.Random(seed).sample(range(total), n))
    return [combination_at(axes, i) for i in picks]
