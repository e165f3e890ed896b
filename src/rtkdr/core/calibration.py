"""Paper 3.4: sensor error correction with binary I-controllers (after HDR, Borenstein).

Each update moves the estimate by one step in the direction given by the sign
of a difference. The step adapts (as in sign-based "Rprop" optimisers): it
grows while the sign stays the same, so a large initial error is closed in
seconds rather than minutes, and halves at each sign reversal, so the estimate
settles to a fine resolution around the truth. The number of sign reversals
says how settled the estimate is.
"""

from __future__ import annotations

from typing import Final
STEP_GROW: Final = 1.2  # step factor while the sign repeats (Rprop's eta+)
STEP_SHRINK: Final = 0.5  # step factor at a sign reversal (Rprop's eta-)


class BinaryIController:
    """value += step * sign, with an adaptive step, clipped to +/- limit (units of ``value``)."""

    __slots__ = ("value", "center", "step", "step_min", "step_max", "limit", "last_sign", "flips", "updates")

    def __init__(self, value: float, step_init: float, step_min: float, step_max: float, limit: float, center: float = 0.0):
        self.value = value
        self.center = center
        self.step = step_init
        self.step_min = step_min
        self.step_max = step_max
        self.limit = limit
        self.last_sign = 0
        self.flips = 0
        self.updates = 0

    def update(self, sign: int) -> float:
        """One binary I-controller step in direction ``sign`` (+1 or -1); returns the new value."""
        if self.last_sign != 0:
            if sign == self.last_sign:
                self.step = min(self.step * STEP_GROW, self.step_max)
            else:
                self.step = max(self.step * STEP_SHRINK, self.step_min)
                self.flips += 1
        # after a reversal the next step neither grows nor shrinks (iRprop-)
        self.last_sign = sign if self.last_sign == 0 or sign == self.last_sign else 0
        self.updates += 1
        v = self.value + sign * self.step
        lo, hi = self.center - self.limit, self.center + self.limit
        self.value = lo if v < lo else hi if v > hi else v
        return self.value

    def settled(self, flips_needed: int) -> bool:
        return self.flips >= flips_needed


def drift_sign(dyaw_sensor_rad: float, dyaw_gps_rad: float) -> int:
    """3.4.1: +1 when the offset-corrected sensor turned more (CCW) than the GPS (raise the offset)."""
    return 1 if dyaw_sensor_rad > dyaw_gps_rad else -1


def mount_sign(climb_dr_m: float, climb_gnss_m: float) -> int:
    """3.4.2 (vertical form): +1 when DR climbed more than the GNSS height says.

    slope = accelerometer slope - mount, so a slope estimated too high (DR climbs
    too much) means the mount angle must grow.
    """
    return 1 if climb_dr_m > climb_gnss_m else -1


def scale_sign(chord_dr_m: float, chord_gnss_m: float) -> int:
    """Wheel scale: +1 when DR covered less ground than the GNSS (scale too small)."""
    return 1 if chord_dr_m < chord_gnss_m else -1
