"""Paper 3.1: road slope from the IMU and the 2D displacement from wheel distance.

Slope from the accelerometers, with the car's own acceleration (wheel speed
differentiated, ``whpAcc``) taken out (eq. 1), blended with the integrated
pitch gyro in a complementary filter whose accelerometer weight falls as
|whpAcc| rises, so hard braking and acceleration lean on the gyro.
"""

from __future__ import annotations

import math
from typing import Final

from rtkdr.core.fmath import isfinite

_atan2: Final = math.atan2  # a static: compiled, math.atan2 is looked up in the module at every call


def slope_from_accel_rad(acc_x_mps2: float, acc_z_mps2: float, whp_acc_mps2: float, mount_pitch_rad: float) -> float:
    """Eq. (1): atan2(accX - whpAcc, accZ) minus the IMU mount pitch [rad], uphill positive.

    acc_x/acc_z: specific force along the IMU's x (forward) and z (up) axes
    [m/s^2]; whp_acc: the vehicle's longitudinal acceleration from the wheels
    [m/s^2]; mount_pitch: the IMU's nose-up pitch relative to the vehicle [rad].
    """
    return _atan2(acc_x_mps2 - whp_acc_mps2, acc_z_mps2) - mount_pitch_rad


def accel_weight(dt_s: float, whp_acc_mps2: float, tau_s: float, accel_ref_mps2: float) -> float:
    """Complementary-filter weight ``a`` of the accelerometer slope, in [0, 1].

    a = (dt / tau) * accel_ref / (accel_ref + |whpAcc|): a time constant ``tau``
    at zero acceleration, stretched in proportion to |whpAcc| (the paper's "a
    inversely proportional to the acceleration"), so the result does not depend
    on the IMU rate.
    """
    a = (dt_s / tau_s) * accel_ref_mps2 / (accel_ref_mps2 + abs(whp_acc_mps2))
    return 1.0 if a > 1.0 else a


def complementary_slope_rad(prev_slope_rad: float, slope_acc_rad: float, pitch_rate_rps: float, dt_s: float, a: float) -> float:
    """Slope_k = a * SlopeAcc_k + (1 - a) * (Slope_{k-1} + pitchRate * dt) [rad]."""
    return a * slope_acc_rad + (1.0 - a) * (prev_slope_rad + pitch_rate_rps * dt_s)


def displacement_2d_m(distance_m: float, slope_rad: float) -> float:
    """Eq. (2): the wheel distance projected onto the plane, Dist * cos(slope) [m]."""
    return distance_m * math.cos(slope_rad)


class RoadSlope:
    """3.1's state: the slope estimate, the wheels' acceleration (whpAcc) and the pitch rate, SI.

    ``update`` takes one IMU sample; ``wheel_accel`` one speed step.
    """

    __slots__ = ("enabled", "tau_s", "accel_ref_mps2", "disagreement_gain", "whp_tau_s", "slope_rad", "pitch_rate_rps",
                 "whp_acc_mps2", "imu_seen", "_imu_t")

    def __init__(self, enabled: bool, tau_s: float, accel_ref_mps2: float, disagreement_gain: float, whp_tau_s: float):
        self.enabled = enabled
        self.tau_s = tau_s
        self.accel_ref_mps2 = accel_ref_mps2
        self.disagreement_gain = disagreement_gain
        self.whp_tau_s = whp_tau_s  # low-pass of the differentiated wheel speed [s]
        self.slope_rad = 0.0
        self.pitch_rate_rps = 0.0
        self.whp_acc_mps2 = 0.0
        self.imu_seen = False
        self._imu_t: float | None = None

    def wheel_accel(self, v_mps: float, v_prev_mps: float, dt_s: float) -> None:
        """whpAcc: the wheel speed differentiated, low-passed (3.1)."""
        acc_raw = (v_mps - v_prev_mps) / dt_s
        k = dt_s / self.whp_tau_s
        self.whp_acc_mps2 += (acc_raw - self.whp_acc_mps2) * (1.0 if k > 1.0 else k)

    def update(self, t_s: float, acc_x_mps2: float, acc_z_mps2: float, gyro_y_rps: float, acc_seen_mps2: float,
               standstill: bool, mount_pitch_rad: float) -> bool:
        """3.1: update the slope from acc_x, acc_z and the pitch gyro (-gyro_y); False if time did not increase.

        Non-finite axes are not used (at least one of the gyro and the accelerometer pair must be finite);
        acc_seen: the acceleration along the road the accelerometers see, their slope removed [m/s^2].
        """
        acc_ok = isfinite(acc_x_mps2) and isfinite(acc_z_mps2)
        gyro_ok = isfinite(gyro_y_rps)
        self.imu_seen = True
        pitch_rate = -gyro_y_rps if gyro_ok else 0.0
        self.pitch_rate_rps = pitch_rate
        t_prev, self._imu_t = self._imu_t, t_s  # a constant IMU latency only shifts the slope by its lag: ignored
        if not self.enabled or t_prev is None:
            if self.enabled and acc_ok:
                self.slope_rad = slope_from_accel_rad(acc_x_mps2, acc_z_mps2, 0.0, mount_pitch_rad)
            return True
        dt = t_s - t_prev
        if dt <= 0.0:
            return False
        if acc_ok:
            # acc_seen reacts at once when the car starts to accelerate, before the low-passed whpAcc does
            whp = 0.0 if standstill else self.whp_acc_mps2  # at rest the wheels see no acceleration
            # and while whpAcc still lags behind what the IMU sees, the accelerometer slope is wrong: lean on the gyro
            acc_mag = max(abs(whp), abs(acc_seen_mps2)) + self.disagreement_gain * abs(acc_seen_mps2 - whp)
            a = accel_weight(dt, acc_mag, self.tau_s, self.accel_ref_mps2)
            slope_acc = slope_from_accel_rad(acc_x_mps2, acc_z_mps2, whp, mount_pitch_rad)
        else:
            a, slope_acc = 0.0, 0.0
        self.slope_rad = complementary_slope_rad(self.slope_rad, slope_acc, pitch_rate, dt, a)
        return True
