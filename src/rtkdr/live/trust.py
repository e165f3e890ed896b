"""What the outputs say about themselves: the engine's fault flags and the session's, as bits, a trust bit, a grown error.

Every output (CAN ``RTKDR_GNSS.FAULTS`` / ``OUTPUT_TRUSTED`` / ``HOST_CLOCK``,
the NMEA GGA quality and GST, the status line) is built from one
:class:`Trust` per step, so they cannot disagree:

* ``faults``: the engine's active flags (``StepOutput.faults``: clock-offset,
  gnss-stale, ...) plus the session's (``host-clock-off``, ``can-silent``,
  ``calibrating`` while the calibration has not settled, ...);
* ``trusted``: False when a fault makes the position itself unreliable beyond
  its error estimate: a host clock off the receiver's UTC and not corrected
  (the fixes are placed at the wrong time: v x offset along the track), GNSS
  frozen, a stream's clock jumping, no wheel speed;
* ``h_std_m`` grown by what a timing fault does to the position: |v| x the
  host clock's uncorrected offset. The engine's own ``clock-offset`` flag sets
  its bit only: its latency estimate is already taking the offset in, and the
  flag comes and goes on a good drive (comma2k19's receiver runs 0.17 s early
  against its bus: 6 % of the steps), where a guessed growth would be noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from rtkdr.core.monitor import FLAG_SEPARATOR, Flag
from rtkdr.core.types import Status
from rtkdr.live.clock import HostClockState, HostClockVerdict

HOST_CLOCK_OFF = "host-clock-off"
CALIBRATING = "calibrating"
CAN_INPUT, GNSS_INPUT = "can-input", "gnss-input"
SENSOR_GLITCH = "sensor-glitch"
# RTKDR_GNSS.FAULTS bit of each fault (rtkdr_output.dbc, docs/live.md); flags not listed set SENSOR_GLITCH
FAULT_BITS: dict[str, int] = {
    HOST_CLOCK_OFF: 0,
    Flag.CLOCK_OFFSET: 1,
    Flag.GNSS_STALE: 2,
    Flag.GNSS_FROZEN: 3,
    Flag.GNSS_REJECTED: 4,
    Flag.TIME_JUMP: 5,
    Flag.WHEELS_STALE: 6,
    Flag.YAW_STALE: 7,
    CALIBRATING: 8,
    CAN_INPUT: 9,  # the CAN input is silent, reconnecting or flooded
    GNSS_INPUT: 10,  # the receiver input is silent, reconnecting or degraded
    SENSOR_GLITCH: 11,  # a spike, a dropout, a glitch, a nan, a duplicate or out-of-order sample was handled
}
UNTRUSTING = frozenset({HOST_CLOCK_OFF, Flag.GNSS_FROZEN, Flag.TIME_JUMP, Flag.WHEELS_STALE})
HOST_CLOCK_CODES = {HostClockState.UNKNOWN: 0, HostClockState.OK: 1, HostClockState.CORRECTED: 2, HostClockState.OFF: 3}


@dataclass(frozen=True)
class Trust:
    faults: tuple[str, ...]  # sorted by bit
    trusted: bool
    h_std_m: float  # the error estimate with the timing faults added [m]
    host_clock: HostClockState

    @property
    def bits(self) -> int:
        """RTKDR_GNSS.FAULTS: one bit per fault (FAULT_BITS)."""
        b = 0
        for f in self.faults:
            b |= 1 << FAULT_BITS.get(f, FAULT_BITS[SENSOR_GLITCH])
        return b


def engine_flags(faults: str) -> tuple[str, ...]:
    """StepOutput.faults ('a;b') as a tuple."""
    return tuple(f for f in faults.split(FLAG_SEPARATOR) if f) if faults else ()


def assess(engine_faults: str, status: str, speed_mps: float, h_std_m: float, clock: HostClockVerdict,
           can_unhealthy: bool, gnss_unhealthy: bool) -> Trust:
    """The Trust of one output (see the module docstring); ``status``: the engine's fusion status."""
    found = set()
    for f in engine_flags(engine_faults):
        found.add(f if f in FAULT_BITS else SENSOR_GLITCH)
    if clock.state == HostClockState.OFF:
        found.add(HOST_CLOCK_OFF)
    if status == Status.CALIBRATING:
        found.add(CALIBRATING)
    if can_unhealthy:
        found.add(CAN_INPUT)
    if gnss_unhealthy:
        found.add(GNSS_INPUT)
    v = abs(speed_mps) if math.isfinite(speed_mps) else 0.0
    grow = 0.0
    if clock.state == HostClockState.OFF and math.isfinite(clock.lag_s):
        grow = v * abs(clock.lag_s)
    h = math.hypot(h_std_m, grow) if math.isfinite(h_std_m) and grow > 0.0 else h_std_m
    faults = tuple(sorted(found, key=lambda f: FAULT_BITS[f]))
    return Trust(faults, not (found & UNTRUSTING), h, clock.state)
