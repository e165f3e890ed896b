"""Typed records that flow into and out of the estimator.

Input samples are what readers yield and the engine consumes; they are
``typing.NamedTuple`` (immutable, typed, and cheap enough to make millions of:
a 1-hour 100 Hz drive is ~1e6 records). All values are SI; a missing value is
``nan``. Times are ``t_s`` on the drive's single clock (see ``rtkdr``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum, StrEnum
from typing import NamedTuple

NAN = math.nan


class Fix(IntEnum):
    """GNSS fix quality, as the NMEA GGA quality code (docs/drive_format.md ``fix``)."""

    NONE = 0
    SINGLE = 1
    DGNSS = 2
    PPS = 3
    RTK_FIXED = 4
    RTK_FLOAT = 5
    DEAD_RECKONING = 6
    MANUAL = 7
    SIMULATION = 8


class GnssFix(NamedTuple):
    """One receiver solution in geodetic coordinates (what GNSS readers yield).

    ``h_std_m`` is the receiver's own 1-sigma horizontal error estimate
    (GST, UBX hAcc, RTKLIB sdn/sde), ``nan`` when the receiver gives none.
    """

    t_s: float
    lat_deg: float
    lon_deg: float
    height_m: float = NAN
    fix: int = Fix.SINGLE
    h_std_m: float = NAN
    std_north_m: float = NAN
    std_east_m: float = NAN
    num_sv: float = NAN
    hdop: float = NAN
    speed_mps: float = NAN
    course_rad: float = NAN  # compass course over ground, clockwise from true north


class GnssPosition(NamedTuple):
    """A GNSS solution in the drive's plane: what the estimator consumes.

    east_m, north_m: grid position of the antenna [m]; up_m: height [m] (nan if
    unknown); fix: :class:`Fix` code; h_std_m: receiver 1-sigma horizontal std
    [m] (nan if unknown: the config's per-fix default is used).
    """

    t_s: float
    east_m: float
    north_m: float
    up_m: float = NAN
    fix: int = Fix.SINGLE
    h_std_m: float = NAN


class WheelSpeed(NamedTuple):
    """Vehicle speed from the CAN bus [m/s]; ``reverse`` True while reversing.

    A negative ``speed_mps`` also means reverse (signed wheel speeds)."""

    t_s: float
    speed_mps: float
    reverse: bool = False


class WheelSpeeds(NamedTuple):
    """Four wheel speeds [m/s]: front-left, front-right, rear-left, rear-right."""

    t_s: float
    fl_mps: float
    fr_mps: float
    rl_mps: float
    rr_mps: float
    reverse: bool = False


class WheelTicks(NamedTuple):
    """Four cumulative wheel-pulse counters (may wrap; see ``VehicleConfig``)."""

    t_s: float
    fl_ticks: float
    fr_ticks: float
    rl_ticks: float
    rr_ticks: float
    reverse: bool = False


class YawRate(NamedTuple):
    """ESC yaw-rate sensor [rad/s], positive turning left (raw: offset included)."""

    t_s: float
    yaw_rate_rps: float


class Imu(NamedTuple):
    """IMU sample, nominally in the vehicle frame: specific force [m/s^2], rates [rad/s].

    The paper's IMU is acc_x (longitudinal), acc_z (vertical) and gyro_y
    (pitch axis); missing axes are ``nan``.
    """

    t_s: float
    acc_x_mps2: float = NAN
    acc_y_mps2: float = NAN
    acc_z_mps2: float = NAN
    gyro_x_rps: float = NAN
    gyro_y_rps: float = NAN
    gyro_z_rps: float = NAN


Sample = GnssPosition | WheelSpeed | WheelSpeeds | WheelTicks | YawRate | Imu


class Stream(StrEnum):
    """The input streams, by the names rejection reasons and time guards use."""

    GNSS = "gnss"
    WHEELS = "wheels"
    YAW_RATE = "yaw_rate"
    IMU = "imu"


class Mode(StrEnum):
    """What the output position rests on (the track's ``mode`` column)."""

    INIT = "init"  # waiting for GNSS and motion: no position yet
    GNSS = "gnss"  # following trusted GNSS (correction converged)
    BLEND = "blend"  # converging linearly toward a trusted GNSS fix (3.5.2)
    DR = "dr"  # dead reckoning only: GNSS missing or not trusted


class Status(StrEnum):
    """Fusion status, as DR modules report it (the ``status`` column)."""

    INITIALISING = "initialising"
    CALIBRATING = "calibrating"  # fused, but the online calibrations have not settled
    FUSED = "fused"
    DR_ONLY = "dr-only"


class Reason(StrEnum):
    """Why a GNSS fix was not applied (``gnss_reject_reason``; counted in ``Engine.rejections``); NONE: applied."""

    NONE = ""
    FIX_TYPE = "fix type not usable"
    NOT_TRUSTED = "validation: interval DR disagrees"
    STD = "receiver std above DR error"
    GATE = "innovation gate"
    TOO_OLD = "fix older than the pose history"
    NAN = "nan/inf in fix"
    NO_HEADING = "waiting for a GPS heading"
    STANDSTILL = "standstill: position held"
    LATCH = "after a jump: large correction waits for longer consistency"


GNSS_BENIGN_REASONS = frozenset((Reason.NONE, Reason.FIX_TYPE, Reason.STD, Reason.TOO_OLD, Reason.NAN, Reason.NO_HEADING,
                                 Reason.STANDSTILL))
"""Reasons a fix is not applied that say nothing against GNSS (every other reason raises ``gnss-rejected``)."""


class StepOutput(NamedTuple):
    """The engine's state after one speed-sensor step: output + diagnostics.

    Position is the vehicle reference point in the plane; ``nan`` while
    ``mode == "init"``. Angles in radians, ``yaw_rad`` is grid yaw (see the
    package docstring). Diagnostics (after ``mode``) are the paper's internal
    variables, so a run can be understood without a debugger.
    """

    t_s: float
    east_m: float
    north_m: float
    yaw_rad: float
    speed_mps: float
    h_std_m: float
    mode: str
    status: str
    # --- diagnostics ---
    slope_rad: float  # 3.1 road slope estimate
    yaw_offset_rps: float  # 3.4.1 yaw-rate drift offset
    mount_pitch_rad: float  # 3.4.2 IMU mount pitch
    wheel_scale: float  # wheel distance scale factor (1 = nominal)
    validation_error_m: float  # 3.3 interval-DR vs GNSS error of the last epoch
    gnss_trusted: bool  # 3.3 trust decision
    gnss_reject_reason: str  # why the last GNSS fix was not applied ("" if applied)
    heading_std_rad: float  # 3.5.3 heading error estimate
    correction_m: float  # 3.5.2 remaining position correction being blended in
    standstill: bool
    reverse: bool
    faults: str = ""  # active fault flags joined by ";" (the track CSV is comma-separated; docs/faults.md); "" when none
    validation_threshold_m: float = NAN  # 3.3 threshold the last epoch's validation error was held against
    gnss_latency_s: float = NAN  # GNSS latency in use: configured + learned (a fix stamped t is valid at t - this)
    yaw_offset_std_rps: float = NAN  # 1-sigma of the yaw-rate offset (Kalman fusion; 0 for the paper's)
    wheel_scale_std: float = NAN  # 1-sigma of the wheel scale (Kalman fusion; 0 for the paper's)
    # --- the last GNSS fix's record: why it was (not) applied (issue 27; rtkdr studio's epoch debugger). Floats
    # only (the track keeps none of them); nan where the step did not get that far ---
    fix_t_s: float = NAN  # receiver stamp of the last fix the engine decided on (a fix sharing a step with a newer one is not shown)
    fix_std_m: float = NAN  # its 1-sigma horizontal as used [m]: the receiver's, else the fix type's default; floored
    fix_std_reported: float = NAN  # 1: fix_std_m is the receiver's; 0: assumed (gnss.std_* default for the fix type)
    validation_base_kind: float = NAN  # index into VALIDATION_BASE_KINDS: what interval DR was replayed from
    validation_base_age_s: float = NAN  # time of validity of the fix minus that of the base epoch [s]
    validation_base_east_m: float = NAN  # the base epoch's reference point [m] (plane)
    validation_base_north_m: float = NAN
    validation_base_yaw_rad: float = NAN  # the heading replayed from (grid yaw): the base's GPS heading, else the held/fused one
    validation_fit_points: float = NAN  # fixes in the curve fit that gave the base's GPS heading (nan: no GPS heading)
    validation_fit_span_s: float = NAN  # ... and the time they span [s] (Kalman fusion)
    validation_distance_m: float = NAN  # odometry distance replayed from the base [m]
    validation_error_fused_m: float = NAN  # the error from the fused heading at the base too (replayed, the worse kept)
    validation_base_fused_yaw_rad: float = NAN  # ... and that fused heading (grid yaw; nan: not replayed)
    validation_passed: float = NAN  # epochs of the trust window (the last validation.consecutive_epochs) under their threshold
    validation_window: float = NAN  # epochs in that window so far (fewer than consecutive_epochs at the start)
    gate_mahalanobis2: float = NAN  # Kalman fusion: the fix's squared Mahalanobis distance against ekf.gate_chi2 (nan: not gated)
    graph_residual_sigma: float = NAN  # fusion.method = graph: the fix's whitened residual at the update after it (nan: not used)
    graph_weight: float = NAN  # ... and its robust (Cauchy) weight there, 0 when left out (refused by the front end)


STEP_FIELDS: tuple[str, ...] = StepOutput._fields
VALIDATION_BASE_KINDS: tuple[str, ...] = ("none", "GPS heading", "standstill heading", "no motion since", "fused heading (fallback)")
"""``StepOutput.validation_base_kind`` by index: none (no epoch old enough with a heading: not validated), the base's
GPS heading, the heading held at a standstill epoch, no motion since the base (no heading needed), the fused heading of
the newest old-enough epoch after an outage (Kalman fusion)."""


@dataclass(frozen=True)
class Calibration:
    """Learned sensor errors (SI): what ``--save-calib`` persists between drives."""

    yaw_offset_rps: float = 0.0
    mount_pitch_rad: float = 0.0
    wheel_scale: float = 1.0
    gnss_latency_s: float = 0.0  # receiver latency estimated on top of gnss.latency_s
    learned: bool = False  # True when carried over from a previous drive: learning starts with fine steps
