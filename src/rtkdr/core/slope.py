"""Paper 3.1: road slope from the IMU and the 2D displacement from wheel distance.

Slope from the accelerometers, with the car's own acceleration (wheel speed
differentiated, ``whpAcc``) taken out (eq. 1), blended with the integrated
pitch gyro in a complementary filter whose accelerometer weight falls as
|whpAcc| rises, so hard braking and acceleration lean on the gyro.
"""

from __future__ import annotations

import math


def slope_from_accel_rad(acc_x_mps2: float, acc_z_mps2: float, whp_acc_mps2: float, mount_pitch_rad: float) -> float:
    """Eq. (1): atan2(accX - whpAcc, accZ) minus the IMU mount pitch [rad], uphill positive.

    acc_x/acc_z: specific force along the IMU's x (forward) and z (up) axes
    [m/s^2]; whp_acc: the vehicle's longitudinal acceleration from the wheels
    [m/s^2]; mount_pitch: the IMU's nose-up pitch relative to the vehicle [rad].
    """
    return math.atan2(acc_x_mps2 - whp_acc_mps2, acc_z_mps2) - mount_pitch_rad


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
