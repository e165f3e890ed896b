"""Outputs of ``rtkdr live``: CAN frames (``rtkdr_output.dbc``) and NMEA GGA/RMC/GST on a TCP server.

One :class:`OutputFix` per wheel-speed step is written to both (and a
heartbeat at a fixed rate while there are no steps, see :mod:`rtkdr.live.loop`).
The CAN set is RTKDR_POSITION, RTKDR_MOTION, RTKDR_STATUS, RTKDR_GNSS in that
order, with one rolling COUNTER (docs/live.md lists every signal with unit and
scale). ``--can-out`` that is not up yet (boot) or goes away is reopened with
backoff; until then its frames are counted as not sent.

NMEA sentences are formatted here rather than with pynmeagps because the
output runs at the wheel-speed rate (~80 Hz): pynmeagps writes the time with
10 ms resolution, which would give consecutive steps the same time stamp.
Here the time has 1 ms, latitude/longitude 7 decimals of minutes (0.2 mm),
and every sentence parses with pynmeagps (tests check it).

GGA quality from the mode: gnss/blend -> the last fix's quality, dr -> 6
(dead reckoning), an untrusted output (:mod:`rtkdr.live.trust`) -> 6 too, init -> 0 (the engine may already carry a pre-init position
along the last fixes' course: it is written, with quality 0 and RMC status V).
GGA altitude is above mean sea level: the last fix's ellipsoidal height minus
the geoid separation the receiver reported (GGA field 11, or UBX NAV-PVT
height - hMSL), and the separation in its field, so altitude + separation is
the ellipsoidal height as NMEA defines it; with no separation from the
receiver the ellipsoidal height is written with separation 0. GGA's age of
differential is the age of the NTRIP corrections (``--ntrip``). GST: rms = h_std, the std of latitude
and longitude each h_std / sqrt(2), so hypot(std_lat, std_lon) = h_std (how
rtkdr's own NMEA reader forms h_std_m).
"""

from __future__ import annotations

import math
import socket
import threading
import time
from dataclasses import dataclass
from importlib import resources
from typing import Any, NamedTuple

from rtkdr.core.types import Fix, Mode, Status
from rtkdr.core.units import MPS_TO_KNOT
from rtkdr.live.status import STATE_CODES, SourceState

OUTPUT_DBC = "rtkdr_output.dbc"
POSITION_ID, MOTION_ID, STATUS_ID, GNSS_ID = 0x5A0, 0x5A1, 0x5A2, 0x5A3
MODE_GNSS_ONLY = "gnss-only"  # a heartbeat's position: the last fix as it came, no fusion
MODE_CODES = {Mode.INIT: 0, Mode.GNSS: 1, Mode.BLEND: 2, Mode.DR: 3, MODE_GNSS_ONLY: 4}
CORR_CODES = {"not-configured": 0, "fresh": 1, "stale": 2, "lost": 3}  # RTKDR_STATUS.CORRECTIONS
CORR_AGE_NA_S = 102.3
CAN_OUT_RETRY_MIN_S, CAN_OUT_RETRY_MAX_S = 0.5, 5.0
STATUS_CODES = {Status.INITIALISING: 0, Status.CALIBRATING: 1, Status.FUSED: 2, Status.DR_ONLY: 3}
H_STD_NA_M = 655.35  # RTKDR_MOTION.H_STD raw 0xFFFF: not available
HEADING_STD_NA_DEG = 327.67
SECONDS_PER_DAY = 86400.0
NMEA_CLIENT_MAX_BACKLOG_BYTES = 256 * 1024  # a client this far behind is disconnected (counted)
_RMC_MODE = {Fix.SINGLE: "A", Fix.DGNSS: "D", Fix.PPS: "P", Fix.RTK_FIXED: "R", Fix.RTK_FLOAT: "F",
             Fix.DEAD_RECKONING: "E", Fix.MANUAL: "M", Fix.SIMULATION: "S"}


def output_dbc_path() -> str:
    """Path of the DBC rtkdr ships for its output (inside the package data)."""
    return str(resources.files("rtkdr.data").joinpath(OUTPUT_DBC))


def load_output_dbc(strict: bool = True) -> Any:
    import cantools

    return cantools.database.load_file(output_dbc_path(), strict=strict)


class OutputFix(NamedTuple):
    """What one step writes: the StepOutput in edge units plus the session's health."""

    t_s: float
    lat_deg: float  # nan while mode is init
    lon_deg: float
    heading_deg: float  # true compass [0, 360); nan if unknown
    speed_mps: float
    h_std_m: float
    heading_std_deg: float
    mode: str
    status: str
    reverse: bool
    standstill: bool
    gnss_trusted: bool
    last_fix: int  # GGA quality of the last fix received (0 none)
    last_height_m: float
    last_num_sv: float
    last_hdop: float
    gnss_state: SourceState
    can_state: SourceState
    dropped: int
    corr_age_s: float = math.nan  # age of the NTRIP corrections (nan: none configured)
    corr_state: SourceState = SourceState.NOT_CONFIGURED
    corr_stale: bool = False  # older than corrections_max_age_s (or none received yet)
    geoid_sep_m: float = math.nan  # the receiver's geoid separation (ellipsoid - MSL)
    faults: tuple[str, ...] = ()  # the engine's and the session's active faults (rtkdr.live.trust)
    trusted: bool = True  # False: a fault makes the position unreliable beyond h_std (rtkdr.live.trust)
    fault_bits: int = 0  # RTKDR_GNSS.FAULTS
    host_clock: int = 0  # RTKDR_GNSS.HOST_CLOCK: 0 unknown, 1 ok, 2 corrected, 3 off

    @property
    def corrections(self) -> str:
        """not-configured | fresh | stale | lost (RTKDR_STATUS.CORRECTIONS)."""
        if self.corr_state == SourceState.NOT_CONFIGURED:
            return "not-configured"
        if not math.isfinite(self.corr_age_s) or self.corr_state != SourceState.CONNECTED:
            return "lost"  # none yet, or the link to the caster is down (rtkdr.live.ntrip)
        return "stale" if self.corr_stale else "fresh"

    @property
    def altitude_msl_m(self) -> float:
        sep = self.geoid_sep_m if math.isfinite(self.geoid_sep_m) else 0.0
        return self.last_height_m - sep


def _clamp(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else hi if v > hi else v


# ---------------------------------------------------------------------------- CAN
class CanOutput:
    """Encodes each step with the shipped DBC and sends it on a python-can bus (``INTERFACE:CHANNEL[?opts]``).

    A bus that cannot be opened (not up yet at boot, adapter unplugged) is not
    fatal: it is retried with backoff from the estimator thread (a failed open
    is fast), ``is_open`` is False meanwhile and the frames are counted in ``not_sent``.
    """

    def __init__(self, channel_url: str):
        import can

        from rtkdr.live.sources import parse_bus_url

        self.spec = parse_bus_url(channel_url, "--can-out")
        self.url = channel_url
        self.db = load_output_dbc()
        self._pos = self.db.get_message_by_frame_id(POSITION_ID)
        self._mot = self.db.get_message_by_frame_id(MOTION_ID)
        self._sta = self.db.get_message_by_frame_id(STATUS_ID)
        self._gns = self.db.get_message_by_frame_id(GNSS_ID)
        self._can = can
        self.bus = None
        self.counter = 0
        self.sent = 0
        self.errors = 0
        self.not_sent = 0
        self.opens = 0
        self.open_failures = 0
        self.last_error = ""
        self._retry_at = 0.0
        self._retry_wait = CAN_OUT_RETRY_MIN_S
        self._closed = False
        self._try_open()

    @property
    def is_open(self) -> bool:
        """False while the bus is down (not up yet, lost); True again after close() (a stop is not a fault)."""
        return self.bus is not None or self._closed

    def _try_open(self) -> None:
        from rtkdr.live.sources import open_bus

        try:
            self.bus = open_bus(self.spec)
        except (self._can.CanError, OSError, ValueError, TypeError) as exc:
            self.open_failures += 1
            self.last_error = f"cannot open {self.url}: {type(exc).__name__}: {exc}"[:200]
            self._retry_at = time.monotonic() + self._retry_wait
            self._retry_wait = min(CAN_OUT_RETRY_MAX_S, 2 * self._retry_wait)
            return
        self.opens += 1
        self._retry_wait = CAN_OUT_RETRY_MIN_S

    def frames(self, o: OutputFix) -> list[tuple[int, bytes]]:
        """(frame id, payload) of the three messages of a step (also used by tests)."""
        valid = math.isfinite(o.lat_deg) and math.isfinite(o.lon_deg)
        pos = self._pos.encode({
            "LATITUDE": _clamp(o.lat_deg, -90.0, 90.0) if valid else 0.0,
            "LONGITUDE": _clamp(o.lon_deg, -180.0, 180.0) if valid else 0.0,
            "POSITION_VALID": int(valid),
        })
        hdg_ok = math.isfinite(o.heading_deg)
        hdg = round(o.heading_deg, 2) % 360.0 if hdg_ok else 0.0  # 359.996 rounds to 360.00: wrap to 0
        mot = self._mot.encode({
            "HEADING": _clamp(hdg, 0.0, 359.99),
            "SPEED": _clamp(o.speed_mps, -327.68, 327.67) if math.isfinite(o.speed_mps) else 0.0,
            "H_STD": _clamp(o.h_std_m, 0.0, H_STD_NA_M) if math.isfinite(o.h_std_m) else H_STD_NA_M,
            "MODE": MODE_CODES.get(o.mode, 0),
            "STATUS": STATUS_CODES.get(o.status, 0),
            "HEADING_VALID": int(hdg_ok),
            "REVERSE": int(o.reverse),
            "COUNTER": self.counter,
            "GNSS_FIX": int(_clamp(o.last_fix, 0, 15)),
        })
        tod = (o.t_s % SECONDS_PER_DAY) if math.isfinite(o.t_s) else 0.0
        hs = o.heading_std_deg
        sta = self._sta.encode({
            "TIME_OF_DAY": round(tod, 3),
            "GNSS_STATE": STATE_CODES[o.gnss_state],
            "CAN_STATE": STATE_CODES[o.can_state],
            "HEADING_STD": _clamp(hs, 0.0, HEADING_STD_NA_DEG) if math.isfinite(hs) else HEADING_STD_NA_DEG,
            "DROPPED": o.dropped % 256,
            "COUNTER": self.counter,
            "GNSS_TRUSTED": int(o.gnss_trusted),
            "STANDSTILL": int(o.standstill),
            "CORRECTIONS": CORR_CODES[o.corrections],
        })
        age = o.corr_age_s
        alt = o.altitude_msl_m
        gns = self._gns.encode({
            "CORR_AGE": _clamp(round(age, 1), 0.0, CORR_AGE_NA_S) if math.isfinite(age) else CORR_AGE_NA_S,
            "NUM_SV": int(_clamp(o.last_num_sv, 0, 63)) if math.isfinite(o.last_num_sv) else 63,
            "ALT_MSL": _clamp(round(alt, 1), -10000.0, 42428.7) if math.isfinite(alt) else 42428.7,
            "COUNTER": self.counter,
            "GNSS_FIX": int(_clamp(o.last_fix, 0, 15)),
            "OUTPUT_TRUSTED": int(o.trusted),
            "FAULTS": o.fault_bits & 0xFFFF,
            "HOST_CLOCK": o.host_clock,
        })
        return [(POSITION_ID, pos), (MOTION_ID, mot), (STATUS_ID, sta), (GNSS_ID, gns)]

    def send(self, o: OutputFix) -> None:
        msgs = self.frames(o)
        self.counter = (self.counter + 1) % 16
        if self.bus is None:
            if not self._closed and time.monotonic() >= self._retry_at:
                self._try_open()
            if self.bus is None:
                self.not_sent += len(msgs)
                return
        for fid, data in msgs:
            try:
                self.bus.send(self._can.Message(arbitration_id=fid, data=data, is_extended_id=False), timeout=0.0)
                self.sent += 1
            except self._can.CanError as exc:
                # a full TX queue or a bus-off must not stop the estimator: counted and reported
                self.errors += 1
                self.last_error = str(exc)[:200]

    def close(self) -> None:
        self._closed = True
        if self.bus is not None:
            self.bus.shutdown()
            self.bus = None


# ---------------------------------------------------------------------------- NMEA
def _checksum(body: str) -> str:
    c = 0
    for ch in body.encode("ascii"):
        c ^= ch
    return f"{c:02X}"


def _sentence(body: str) -> bytes:
    return f"${body}*{_checksum(body)}\r\n".encode("ascii")


def _hhmmss(t_s: float) -> tuple[str, str]:
    """UTC time of day 'hhmmss.sss' and date 'ddmmyy' of unix seconds."""
    ms_total = int(round(t_s * 1000.0))
    day, ms = divmod(ms_total, 86_400_000)
    h, rem = divmod(ms, 3_600_000)
    m, rem = divmod(rem, 60_000)
    s, msec = divmod(rem, 1000)
    d = time.gmtime(day * 86400)
    return f"{h:02d}{m:02d}{s:02d}.{msec:03d}", f"{d.tm_mday:02d}{d.tm_mon:02d}{d.tm_year % 100:02d}"


def _latlon(lat: float, lon: float) -> str:
    """'ddmm.mmmmmmm,N,dddmm.mmmmmmm,E' (7 decimals of minutes: 0.2 mm)."""
    out = []
    for v, width, pos, neg in ((lat, 2, "N", "S"), (lon, 3, "E", "W")):
        a = abs(v)
        deg = int(a)
        minutes = round((a - deg) * 60.0, 7)
        if minutes >= 60.0:  # rounding carried into the next degree
            deg, minutes = deg + 1, minutes - 60.0
        out.append(f"{deg:0{width}d}{minutes:010.7f},{pos if v >= 0 else neg}")
    return ",".join(out)


def _num(v: float, fmt: str) -> str:
    return format(v, fmt) if math.isfinite(v) else ""


def gga_quality(o: OutputFix) -> int:
    if not o.trusted and o.mode != Mode.INIT:
        return int(Fix.DEAD_RECKONING)  # "estimated": never a GNSS quality for a position a fault makes unreliable
    if o.mode in (Mode.GNSS, Mode.BLEND, MODE_GNSS_ONLY):
        return o.last_fix
    if o.mode == Mode.DR:
        return int(Fix.DEAD_RECKONING)
    return int(Fix.NONE)


NMEA_TYPES = ("GGA", "RMC", "GST")


def nmea_sentences(o: OutputFix, talker: str = "GN", types: tuple[str, ...] = NMEA_TYPES) -> bytes:
    """GGA + RMC + GST of one step (``types``: which of them, in this order)."""
    hms, dmy = _hhmmss(o.t_s)
    valid = math.isfinite(o.lat_deg) and math.isfinite(o.lon_deg)
    q = gga_quality(o) if valid else 0
    pos = _latlon(o.lat_deg, o.lon_deg) if valid else ",,,"
    valid_rmc = valid and o.mode != Mode.INIT  # a pre-init position is carried along, not yet fused: RMC says V
    sv = f"{int(o.last_num_sv):02d}" if math.isfinite(o.last_num_sv) else ""
    sep = o.geoid_sep_m if math.isfinite(o.geoid_sep_m) else 0.0
    age = _num(o.corr_age_s, ".1f") if valid and o.corr_state != SourceState.NOT_CONFIGURED else ""
    has_alt = valid and math.isfinite(o.last_height_m)
    gga = (f"{talker}GGA,{hms},{pos},{q},{sv},{_num(o.last_hdop, '.1f')},"
           f"{_num(o.altitude_msl_m, '.3f') if has_alt else ''},M,{format(sep, '.3f') if has_alt else ''},M,{age},")
    # course over ground: the heading, turned round while reversing
    cog = (o.heading_deg + (180.0 if o.reverse else 0.0)) % 360.0 if math.isfinite(o.heading_deg) else math.nan
    mode = _RMC_MODE.get(q, "N") if valid_rmc else "N"
    rmc = (f"{talker}RMC,{hms},{'A' if valid_rmc else 'V'},{pos},{_num(abs(o.speed_mps) * MPS_TO_KNOT, '.3f')},"
           f"{_num(cog, '.2f')},{dmy},,,{mode},{'S' if valid_rmc else 'V'}")
    h = o.h_std_m if valid else math.nan
    axis = h / math.sqrt(2.0) if math.isfinite(h) else math.nan
    gst = f"{talker}GST,{hms},{_num(h, '.3f')},{_num(axis, '.3f')},{_num(axis, '.3f')},0.0,{_num(axis, '.4f')},{_num(axis, '.4f')},"
    body = {"GGA": gga, "RMC": rmc, "GST": gst}
    return b"".join(_sentence(body[t]) for t in types)


@dataclass
class _Client:
    sock: socket.socket
    addr: str
    backlog: bytearray


class NmeaServer:
    """A TCP server (``tcp://HOST:PORT``; port 0 picks a free one) broadcasting NMEA to every client.

    ``broadcast`` never blocks the estimator: each client has a non-blocking
    socket and a backlog; a client more than 256 KiB behind is disconnected
    and counted. Accepting runs in its own thread.
    """

    def __init__(self, url: str):
        if not url.startswith("tcp://"):
            raise ValueError(f"--nmea-out {url!r}: expected tcp://HOST:PORT")
        from urllib.parse import parse_qs

        rest, _, query = url[len("tcp://"):].partition("?")
        opts = {k: v[-1] for k, v in parse_qs(query, keep_blank_values=True).items()}
        if set(opts) - {"sentences"}:
            raise ValueError(f"--nmea-out {url!r}: unknown option(s) {sorted(set(opts) - {'sentences'})} (known: sentences)")
        types = tuple(t.strip().upper() for t in opts.get("sentences", ",".join(NMEA_TYPES)).split(",") if t.strip())
        if not types or set(types) - set(NMEA_TYPES):
            raise ValueError(f"--nmea-out {url!r}: sentences must be a list of {', '.join(NMEA_TYPES)}")
        self.types = types
        host, _, port = rest.rpartition(":")
        if not host or not port.isdigit():
            raise ValueError(f"--nmea-out {url!r}: expected tcp://HOST:PORT")
        self.sock = socket.create_server((host, int(port)), reuse_port=False)
        self.sock.settimeout(0.05)
        self.address = self.sock.getsockname()[:2]
        self._clients: list[_Client] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self.sent_bytes = 0
        self.dropped_clients = 0
        self.accepted = 0
        self._thread = threading.Thread(target=self._accept_loop, name="rtkdr-live-nmea-server", daemon=False)
        self._thread.start()

    @property
    def port(self) -> int:
        return int(self.address[1])

    @property
    def n_clients(self) -> int:
        with self._lock:
            return len(self._clients)

    def _accept_loop(self) -> None:
        while not self._stop.is_set():
            try:
                conn, addr = self.sock.accept()
            except socket.timeout:
                continue
            except OSError:
                if self._stop.is_set():
                    return
                continue  # a failed accept (client gone during the handshake): keep serving
            conn.setblocking(False)
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            with self._lock:
                self._clients.append(_Client(conn, f"{addr[0]}:{addr[1]}", bytearray()))
                self.accepted += 1

    def broadcast(self, data: bytes) -> None:
        with self._lock:
            keep = []
            for c in self._clients:
                c.backlog += data
                try:
                    n = c.sock.send(c.backlog)
                    del c.backlog[:n]
                except BlockingIOError:
                    pass
                except OSError:
                    c.sock.close()  # client went away
                    continue
                if len(c.backlog) > NMEA_CLIENT_MAX_BACKLOG_BYTES:
                    self.dropped_clients += 1
                    c.sock.close()
                    continue
                keep.append(c)
            self._clients = keep
            self.sent_bytes += len(data)

    def close(self) -> None:
        self._stop.set()
        self._thread.join()
        with self._lock:
            for c in self._clients:
                c.sock.close()
            self._clients = []
        self.sock.close()
