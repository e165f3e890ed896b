"""The live map's channels: topics, JSON schemas and messages (Foxglove WebSocket and MCAP share them).

Topics (JSON encoding, JSON-schema schemas):

* ``/rtkdr/pose`` -- ``foxglove.LocationFix``: the fused position of the
  reference point, covariance from h_std (east/north variance h_std^2 / 2
  each, so their sum is h_std^2); Foxglove's Map panel draws it; altitude =
  the last fix's ellipsoidal height (rtkdr does not estimate height), its
  variance that fix's vertical std squared, taken as ``VERTICAL_PER_HORIZONTAL``
  x its horizontal std where the receiver gives none; an unknown height is altitude 0 with variance
  ``UNKNOWN_VARIANCE_M2`` (the schema has no "unknown" for one axis), never 0
  (which claims it exactly known);
* ``/rtkdr/gnss`` -- ``foxglove.LocationFix``: each receiver fix as it came
  (covariance from its std, or unknown);
* ``/rtkdr/status`` -- ``rtkdr.Status``: mode, fusion status, h_std_m,
  heading_deg, speed_mps, source states, corrections age (for plots).

Times: ``timestamp`` = the sample time (UTC); MCAP log time = the same in ns.
No third-party import here (the mcap exporter and the live publisher both use it).
"""

from __future__ import annotations

import json
import math
from typing import Any

POSE_TOPIC, GNSS_TOPIC, STATUS_TOPIC = "/rtkdr/pose", "/rtkdr/gnss", "/rtkdr/status"
LOCATION_FIX = "foxglove.LocationFix"
STATUS = "rtkdr.Status"
COVARIANCE_APPROXIMATED, COVARIANCE_DIAGONAL_KNOWN, COVARIANCE_UNKNOWN = 1, 2, 0
VERTICAL_PER_HORIZONTAL = 1.7  # a receiver's vertical std / horizontal std (VDOP/HDOP is 1.5-2 in open sky)
UNKNOWN_VARIANCE_M2 = 1e10  # (100 km)^2: an axis whose value is not known

_TIME = {"type": "object", "properties": {"sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0}}}
LOCATION_FIX_SCHEMA: dict[str, Any] = {
    "title": LOCATION_FIX,
    "description": "A navigation satellite fix for any Global Navigation Satellite System",
    "type": "object",
    "properties": {
        "timestamp": _TIME,
        "frame_id": {"type": "string"},
        "latitude": {"type": "number", "description": "Latitude in degrees"},
        "longitude": {"type": "number", "description": "Longitude in degrees"},
        "altitude": {"type": "number", "description": "Altitude in meters"},
        "position_covariance": {"type": "array", "items": {"type": "number"}, "minItems": 9, "maxItems": 9,
                                "description": "Position covariance (m^2), ENU, row-major 3x3"},
        "position_covariance_type": {"type": "integer", "description": "0 unknown, 1 approximated, 2 diagonal known, 3 known"},
    },
}
STATUS_SCHEMA: dict[str, Any] = {
    "title": STATUS,
    "description": "rtkdr fusion state of one output (null: not available)",
    "type": "object",
    "properties": {
        "timestamp": _TIME,
        "mode": {"type": "string"},
        "status": {"type": "string"},
        "h_std_m": {"type": ["number", "null"]},
        "heading_deg": {"type": ["number", "null"]},
        "speed_mps": {"type": ["number", "null"]},
        "gnss_state": {"type": "string"},
        "can_state": {"type": "string"},
        "corrections": {"type": "string"},
        "corrections_age_s": {"type": ["number", "null"]},
        "trusted": {"type": "boolean", "description": "false: a fault makes the position unreliable beyond h_std_m"},
        "faults": {"type": "array", "items": {"type": "string"}, "description": "active faults (rtkdr.live.trust)"},
        "host_clock": {"type": "string", "description": "unknown | ok | corrected | off"},
    },
}
SCHEMAS = {POSE_TOPIC: (LOCATION_FIX, LOCATION_FIX_SCHEMA), GNSS_TOPIC: (LOCATION_FIX, LOCATION_FIX_SCHEMA),
           STATUS_TOPIC: (STATUS, STATUS_SCHEMA)}


def stamp(t_s: float) -> dict[str, int]:
    ns = time_ns(t_s)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def time_ns(t_s: float) -> int:
    return int(round(t_s * 1e9)) if math.isfinite(t_s) and t_s > 0 else 0


def _num(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def location_fix(t_s: float, lat_deg: float, lon_deg: float, altitude_m: float, std_east_m: float, std_north_m: float,
                 frame_id: str, std_up_m: float = math.nan) -> dict[str, Any]:
    """A LocationFix (stds in m, ENU). Horizontal std nan -> covariance unknown. Altitude nan -> 0 with the up variance
    UNKNOWN_VARIANCE_M2 (type "approximated"); altitude known, ``std_up_m`` nan -> VERTICAL_PER_HORIZONTAL x the
    horizontal std (the diagonal stays "known": the horizontal one is the estimator's own)."""
    known = math.isfinite(std_east_m) and math.isfinite(std_north_m)
    if not known:
        cov, kind = [0.0] * 9, COVARIANCE_UNKNOWN
    else:
        kind = COVARIANCE_DIAGONAL_KNOWN
        if not math.isfinite(altitude_m):
            var_up, kind = UNKNOWN_VARIANCE_M2, COVARIANCE_APPROXIMATED
        elif math.isfinite(std_up_m):
            var_up = std_up_m ** 2
        else:
            var_up = (VERTICAL_PER_HORIZONTAL * math.hypot(std_east_m, std_north_m)) ** 2
        cov = [std_east_m ** 2, 0.0, 0.0, 0.0, std_north_m ** 2, 0.0, 0.0, 0.0, var_up]
    return {"timestamp": stamp(t_s), "frame_id": frame_id, "latitude": float(lat_deg), "longitude": float(lon_deg),
            "altitude": float(altitude_m) if math.isfinite(altitude_m) else 0.0, "position_covariance": cov,
            "position_covariance_type": kind}


def pose_message(t_s: float, lat_deg: float, lon_deg: float, altitude_m: float, h_std_m: float,
                 std_up_m: float = math.nan) -> dict[str, Any]:
    """The fused pose: h_std split over east and north; altitude and its std as :func:`location_fix` takes them."""
    axis = h_std_m / math.sqrt(2.0) if math.isfinite(h_std_m) else math.nan
    return location_fix(t_s, lat_deg, lon_deg, altitude_m, axis, axis, "rtkdr", std_up_m)


def status_message(t_s: float, mode: str, status: str, h_std_m: float, heading_deg: float, speed_mps: float,
                   gnss_state: str = "", can_state: str = "", corrections: str = "not-configured",
                   corrections_age_s: float = math.nan, trusted: bool = True, faults: tuple[str, ...] = (),
                   host_clock: str = "unknown") -> dict[str, Any]:
    return {"timestamp": stamp(t_s), "mode": str(mode), "status": str(status), "h_std_m": _num(h_std_m),
            "heading_deg": _num(heading_deg), "speed_mps": _num(speed_mps), "gnss_state": gnss_state,
            "can_state": can_state, "corrections": corrections, "corrections_age_s": _num(corrections_age_s),
            "trusted": bool(trusted), "faults": list(faults), "host_clock": host_clock}


HOST_CLOCK_NAMES = ("unknown", "ok", "corrected", "off")  # OutputFix.host_clock codes


def output_status_message(o: Any) -> dict[str, Any]:
    """The /rtkdr/status message of a live output (an ``rtkdr.live.outputs.OutputFix``), faults and trust included."""
    return status_message(o.t_s, o.mode, o.status, o.h_std_m, o.heading_deg, o.speed_mps, o.gnss_state.value,
                          o.can_state.value, o.corrections, o.corr_age_s, o.trusted, o.faults, HOST_CLOCK_NAMES[o.host_clock])


def schema_bytes(topic: str) -> tuple[str, bytes]:
    name, schema = SCHEMAS[topic]
    return name, json.dumps(schema).encode("utf-8")
