"""The drive.toml ``[can]`` map: which DBC signal is which rtkdr input, and its unit.

Format (docs/drive_format.md)::

    [can]
    log = "can.log"              # optional: the log file (else every CAN log in the folder)
    dbc = "vehicle.dbc"
    channel = "can0"             # optional default bus filter
    wheel_speed_fl = { message = "WHEEL_SPEEDS", signal = "WHEEL_SPEED_FL", unit = "kph" }
    yaw_rate = { message = "ESP_STATUS", signal = "YAW_RATE", unit = "deg/s", sign = 1 }
    gear = { message = "GEAR_PACKET", signal = "GEAR", reverse_value = "R" }

Each entry converts ``decoded * sign * unit_factor`` to SI (m/s, rad/s, m/s^2,
ticks). ``unit`` may be omitted if the DBC signal's own unit is one we know.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rtkdr.core.units import DEG_TO_RAD, KMH_TO_MPS, MPH_TO_MPS, STANDARD_GRAVITY_MPS2
from rtkdr.io.errors import DriveFormatError


# unit category -> {spelling: factor to SI}
SPEED_UNITS = {"kph": KMH_TO_MPS, "km/h": KMH_TO_MPS, "kmh": KMH_TO_MPS, "mps": 1.0, "m/s": 1.0, "mph": MPH_TO_MPS}
RATE_UNITS = {"deg/s": DEG_TO_RAD, "dps": DEG_TO_RAD, "°/s": DEG_TO_RAD, "rad/s": 1.0, "rps": 1.0}
ACC_UNITS = {"g": STANDARD_GRAVITY_MPS2, "m/s^2": 1.0, "m/s2": 1.0, "mps2": 1.0, "m/s²": 1.0}
TICK_UNITS = {"ticks": 1.0, "tick": 1.0, "count": 1.0, "": 1.0}
STATE_UNITS = {"": 1.0}

WHEEL_SPEED_KEYS = ("wheel_speed_fl", "wheel_speed_fr", "wheel_speed_rl", "wheel_speed_rr")
WHEEL_TICK_KEYS = ("wheel_ticks_fl", "wheel_ticks_fr", "wheel_ticks_rl", "wheel_ticks_rr")
ACC_KEYS = ("acc_x", "acc_y", "acc_z")
GYRO_KEYS = ("gyro_x", "gyro_y", "gyro_z")
IMU_KEYS = ACC_KEYS + GYRO_KEYS
STATE_KEYS = ("gear", "reverse")

UNITS_BY_KEY: dict[str, dict[str, float]] = {
    **{k: SPEED_UNITS for k in WHEEL_SPEED_KEYS + ("vehicle_speed",)},
    **{k: TICK_UNITS for k in WHEEL_TICK_KEYS},
    "yaw_rate": RATE_UNITS,
    **{k: ACC_UNITS for k in ACC_KEYS},
    **{k: RATE_UNITS for k in GYRO_KEYS},
    **{k: STATE_UNITS for k in STATE_KEYS},
}
SIGNAL_KEYS = tuple(UNITS_BY_KEY)
SETTING_KEYS = ("log", "dbc", "channel", "reverse_value")
ENTRY_FIELDS = ("message", "signal", "unit", "sign", "channel", "reverse_value")


@dataclass(frozen=True)
class CanSignal:
    """One mapped input: DBC ``message``/``signal``, conversion to SI, optional bus filter.

    ``unit`` is None when the drive.toml leaves it to the DBC; ``factor`` is then
    resolved against the DBC by :func:`resolve_unit` (see ``rtkdr.io.readers.can``).
    ``reverse_value`` (gear only): the gear value meaning reverse, a DBC choice
    name (``"R"``) or a number.
    """

    key: str
    message: str
    signal: str
    unit: str | None
    sign: float
    channel: str | None
    reverse_value: str | float | None = None


@dataclass(frozen=True)
class CanMap:
    """The parsed ``[can]`` table. Paths are resolved against the drive folder."""

    dbc_path: Path
    log: Path | None
    channel: str | None
    signals: tuple[CanSignal, ...]
    source: str = "drive.toml"

    def get(self, key: str) -> CanSignal | None:
        for s in self.signals:
            if s.key == key:
                return s
        return None

    @property
    def keys(self) -> tuple[str, ...]:
        return tuple(s.key for s in self.signals)


def resolve_unit(sig: CanSignal, dbc_unit: str | None, source: str) -> float:
    """Factor from the decoded value to SI for ``sig`` (drive.toml unit, else the DBC's)."""
    table = UNITS_BY_KEY[sig.key]
    unit = sig.unit if sig.unit is not None else (dbc_unit or "")
    u = unit.strip()
    factor = table.get(u, table.get(u.lower()))
    if factor is None:
        origin = "drive.toml" if sig.unit is not None else "the DBC (no unit in drive.toml)"
        raise DriveFormatError(
            source,
            f"[can] {sig.key}: unit {unit!r} from {origin} is not one of {sorted(k for k in table if k)}",
            column=sig.key,
        )
    return factor


def parse_can_map(table: dict[str, Any], folder: Path, *, source: str | Path = "drive.toml") -> CanMap:
    """Validate a drive.toml ``[can]`` table; every problem is a DriveFormatError naming the key."""
    src = str(source)
    if not isinstance(table, dict):
        raise DriveFormatError(src, "[can] must be a table")
    dbc = table.get("dbc")
    if not isinstance(dbc, str) or not dbc:
        raise DriveFormatError(src, "[can] needs dbc = \"<file>.dbc\"", column="dbc")
    log = table.get("log")
    if log is not None and not isinstance(log, str):
        raise DriveFormatError(src, "[can] log must be a file name", column="log")
    channel = table.get("channel")
    if channel is not None:
        channel = str(channel)
    default_reverse = table.get("reverse_value")
    signals: list[CanSignal] = []
    for key, value in table.items():
        if key in SETTING_KEYS:
            continue
        if key not in SIGNAL_KEYS:
            raise DriveFormatError(src, f"[can] unknown key {key!r}; known: {', '.join(SIGNAL_KEYS)}", column=key)
        if not isinstance(value, dict):
            raise DriveFormatError(src, f"[can] {key} must be {{ message = ..., signal = ... }}", column=key)
        extra = set(value) - set(ENTRY_FIELDS)
        if extra:
            raise DriveFormatError(src, f"[can] {key}: unknown field(s) {sorted(extra)}", column=key)
        msg, sig = value.get("message"), value.get("signal")
        if not isinstance(msg, str) or not isinstance(sig, str) or not msg or not sig:
            raise DriveFormatError(src, f"[can] {key} needs message and signal names", column=key)
        unit = value.get("unit")
        if unit is not None and not isinstance(unit, str):
            raise DriveFormatError(src, f"[can] {key}: unit must be a string", column=key)
        sign = value.get("sign", 1)
        if isinstance(sign, bool) or not isinstance(sign, (int, float)) or sign not in (1, -1):
            raise DriveFormatError(src, f"[can] {key}: sign must be 1 or -1, not {sign!r}", column=key)
        rv = value.get("reverse_value", default_reverse if key == "gear" else None)
        if key == "gear" and rv is None:
            raise DriveFormatError(src, "[can] gear needs reverse_value (e.g. \"R\" or 16)", column=key)
        if rv is not None and (isinstance(rv, bool) or not isinstance(rv, (str, int, float))):
            raise DriveFormatError(src, f"[can] {key}: reverse_value must be a name or a number", column=key)
        ch = value.get("channel", channel)
        cs = CanSignal(key=key, message=msg, signal=sig, unit=unit, sign=float(sign),
                       channel=None if ch is None else str(ch), reverse_value=rv)
        if unit is not None:
            resolve_unit(cs, None, src)  # fail early on a unit we cannot convert
        signals.append(cs)
    if not signals:
        raise DriveFormatError(src, "[can] maps no signals")
    keys = {s.key for s in signals}
    for group in (WHEEL_SPEED_KEYS, WHEEL_TICK_KEYS):
        present = keys & set(group)
        if present and present != set(group):
            missing = sorted(set(group) - present)
            raise DriveFormatError(src, f"[can] maps {sorted(present)} but not {missing}: all four wheels are needed")
    return CanMap(
        dbc_path=(folder / dbc),
        log=None if log is None else folder / log,
        channel=channel,
        signals=tuple(signals),
        source=src,
    )
