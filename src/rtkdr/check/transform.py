"""Sensor conventions as a transform of the loaded streams: drive.toml's convention keys and `rtkdr run`'s fixes.

The keys (docs/drive_format.md, docs/check.md): ``[vehicle] yaw_rate_scale`` (the yaw rate as read is
multiplied by it: -1 flips the sign, 57.29578 reads a ``yaw_rate_dps`` column that holds rad/s),
``[vehicle] wheel_speed_scale`` (wheel speeds multiplied: 0.277778 for km/h in the ``_mps`` columns,
0.44704 for mph), ``[imu] axes`` (which file axis is the vehicle's x, y and z, e.g. ``"z,y,-x"``; the same for
the accelerometer and the gyro) and ``[imu] gyro_z_scale`` (gyro z multiplied, after ``axes``). Imports only
rtkdr.core: the drive reader applies it when it loads a folder.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from rtkdr.core.types import Imu, WheelSpeed, WheelSpeeds, YawRate

IDENTITY_AXES = "x,y,z"
_AXIS = {"x": 0, "y": 1, "z": 2}


def parse_axes(text: str) -> np.ndarray:
    """``"z,y,-x"`` -> the 3x3 signed permutation M with vehicle = M @ file (ValueError if not one)."""
    parts = [p.strip().lower() for p in str(text).split(",")]
    m = np.zeros((3, 3))
    if len(parts) != 3:
        raise ValueError(f"axes {text!r}: need three comma-separated axes, e.g. \"x,y,z\" or \"z,y,-x\"")
    for row, p in enumerate(parts):
        sign = -1.0 if p.startswith("-") else 1.0
        name = p.lstrip("+-")
        if name not in _AXIS:
            raise ValueError(f"axes {text!r}: {p!r} is not x, y or z (with an optional minus sign)")
        m[row, _AXIS[name]] = sign
    if sorted(abs(m).argmax(axis=1).tolist()) != [0, 1, 2]:
        raise ValueError(f"axes {text!r}: each of x, y and z must appear once")
    return m


def axes_text(m: np.ndarray) -> str:
    names = "xyz"
    out = []
    for row in m:
        j = int(abs(row).argmax())
        out.append(("-" if row[j] < 0 else "") + names[j])
    return ",".join(out)


@dataclass(frozen=True)
class Conventions:
    """What to do to the streams as read (identity by default); see the module docstring for the keys.

    ticks_per_rev_scale: multiplies drive.toml's ``[vehicle] ticks_per_rev`` (a wrong tick count).
    """

    yaw_rate_scale: float = 1.0
    wheel_speed_scale: float = 1.0
    imu_axes: str = IDENTITY_AXES
    gyro_z_scale: float = 1.0
    ticks_per_rev_scale: float = 1.0

    @classmethod
    def from_config(cls, config: dict[str, Any]) -> "Conventions":
        vehicle, imu = config.get("vehicle", {}), config.get("imu", {})
        return cls(yaw_rate_scale=float(vehicle.get("yaw_rate_scale", 1.0)), wheel_speed_scale=float(vehicle.get("wheel_speed_scale", 1.0)),
                   imu_axes=axes_text(parse_axes(imu.get("axes", IDENTITY_AXES))), gyro_z_scale=float(imu.get("gyro_z_scale", 1.0)))

    @property
    def identity(self) -> bool:
        return self == Conventions()

    def _matrices(self) -> tuple[np.ndarray, np.ndarray]:
        a = parse_axes(self.imu_axes)
        return a, np.diag([1.0, 1.0, self.gyro_z_scale]) @ a

    def then(self, other: "Conventions") -> "Conventions":
        """This transform followed by ``other`` (one transform)."""
        a1, g1 = self._matrices()
        a2, g2 = other._matrices()
        a, g = a2 @ a1, g2 @ g1
        gz = float((g @ a.T)[2, 2])  # a is orthogonal: a.T is its inverse
        return Conventions(yaw_rate_scale=self.yaw_rate_scale * other.yaw_rate_scale,
                           wheel_speed_scale=self.wheel_speed_scale * other.wheel_speed_scale,
                           imu_axes=axes_text(a), gyro_z_scale=gz, ticks_per_rev_scale=self.ticks_per_rev_scale * other.ticks_per_rev_scale)

    def apply(self, drive):
        """The drive with its streams transformed (the same object when this is the identity)."""
        if self.identity:
            return drive
        changes: dict[str, Any] = {}
        if self.yaw_rate_scale != 1.0 and drive.yaw_rate:
            k = self.yaw_rate_scale
            changes["yaw_rate"] = [YawRate(s.t_s, s.yaw_rate_rps * k) for s in drive.yaw_rate]
        if self.wheel_speed_scale != 1.0 and drive.wheels:
            changes["wheels"] = _scaled_wheels(drive.wheels, self.wheel_speed_scale)
        if (self.imu_axes != IDENTITY_AXES or self.gyro_z_scale != 1.0) and drive.imu:
            changes["imu"] = _mapped_imu(drive.imu, *self._matrices())
        if self.ticks_per_rev_scale != 1.0:
            vehicle = dict(drive.config.get("vehicle", {}))
            if "ticks_per_rev" in vehicle:
                vehicle["ticks_per_rev"] = float(vehicle["ticks_per_rev"]) * self.ticks_per_rev_scale
                changes["config"] = {**drive.config, "vehicle": vehicle}
        return replace(drive, **changes) if changes else drive


def _scaled_wheels(wheels: list, k: float) -> list:
    first = wheels[0]
    if isinstance(first, WheelSpeeds):
        return [WheelSpeeds(s.t_s, s.fl_mps * k, s.fr_mps * k, s.rl_mps * k, s.rr_mps * k, s.reverse) for s in wheels]
    if isinstance(first, WheelSpeed):
        return [WheelSpeed(s.t_s, s.speed_mps * k, s.reverse) for s in wheels]
    return wheels  # tick counters: their scale is ticks_per_rev


def _mapped_imu(imu: list[Imu], acc_m: np.ndarray, gyro_m: np.ndarray) -> list[Imu]:
    arr = np.array([tuple(s) for s in imu], dtype=float)  # columns: t, acc xyz, gyro xyz
    acc, gyro = arr[:, 1:4], arr[:, 4:7]
    # a signed permutation: each output column is one input column (nan stays nan, absent stays absent)
    def mapped(m: np.ndarray, v: np.ndarray) -> np.ndarray:
        out = np.empty_like(v)
        for row in range(3):
            j = int(abs(m[row]).argmax())
            out[:, row] = v[:, j] * m[row, j]
        return out

    acc, gyro = mapped(acc_m, acc), mapped(gyro_m, gyro)
    cols = [arr[:, 0], *acc.T, *gyro.T]
    return [Imu(*row) for row in zip(*(c.tolist() for c in cols))]
