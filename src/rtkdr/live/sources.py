"""Input sources of ``rtkdr live``: each runs in its own thread and hands items to the loop's queue.

GNSS (:class:`GnssSource`), bytes parsed by :class:`GnssStreamParser`:

* ``serial:///dev/ttyACM0?baud=115200`` -- pyserial ``serial_for_url``. A port
  that disappears (receiver unplugged) raises on read; the source closes it and
  reopens the same path with exponential backoff until it is back.
* ``tcp://HOST:PORT`` -- a TCP client (e.g. ``str2str`` or a receiver's TCP
  output); a closed or failed connection is reconnected with backoff.
* ``file://PATH`` -- an NMEA/UBX log, paced at real time by the session's
  :class:`~rtkdr.live.clock.Pacer` (``--speed``).

Query options: ``proto=auto|nmea|ubx`` (default auto: both, as u-blox interleaves them).

CAN (:class:`CanSource`):

* ``socketcan:can0``, ``virtual:NAME``, or any python-can ``INTERFACE:CHANNEL``
  -- ``can.Bus(interface=..., channel=...)``; frames are timestamped by the bus
  (kernel receive time for SocketCAN) and that is their sample time ``t_s``.
  Frames of ids the ``[can]`` map does not use are counted and dropped right
  here: they never enter the queue, so a flood of them cannot push out the
  frames rtkdr needs. Bus errors close the bus and reopen it with backoff.
* ``file://can.log`` -- a candump/ASC/BLF/TRC log through the existing CAN
  readers (same decoding as ``rtkdr run``), paced like a GNSS file.

Sample-time clocks: GNSS fixes carry receiver UTC, CAN frames the host clock.
On the car the host clock must be UTC-disciplined (chrony/NTP, ideally with
the receiver's PPS); a constant residual is what ``gnss.latency_s`` and the
engine's latency estimate absorb.
"""

from __future__ import annotations

import math
import socket
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable
from urllib.parse import parse_qs

from rtkdr.core.types import GnssFix, Imu, YawRate
from rtkdr.io.errors import DriveFormatError, ReadReport
from rtkdr.io.readers.context import ReaderContext
from rtkdr.live.clock import Clock, Pacer
from rtkdr.live.status import SourceState, SourceStatus
from rtkdr.live.stream_nmea import PROTOCOLS, GnssStreamParser

READ_CHUNK_BYTES = 4096
CAN_RECV_TIMEOUT_S = 0.02  # a blocked recv re-checks the stop event this often
RATE_WINDOW_S = 1.0  # CAN frame rate is measured over this window (loop clock)
SERIAL_DEFAULT_BAUD = 115200
DEGRADED_HOLD_S = 2.0  # a corrupt input keeps the GNSS state degraded this long (loop clock)
NO_FIX_DEGRADED_S = 3.0  # bytes arriving but no fix for this long: degraded
CORRUPT_MARKERS = ("checksum", "junk", "non-NMEA", "non-UBX", "truncated", "unparseable", "implausible")  # reject reasons that mean garbage


class SourceUrlError(ValueError):
    """A --gnss / --can URL rtkdr cannot use (the message says what would work)."""


@dataclass(frozen=True)
class SourceTiming:
    """How sources react to faults (all from LiveConfig)."""

    reconnect_min_s: float = 0.05
    reconnect_max_s: float = 2.0
    epoch_idle_s: float = 0.03


# ---------------------------------------------------------------------------- URLs
@dataclass(frozen=True)
class GnssUrl:
    kind: str  # serial | tcp | file
    target: str  # device path, "host:port", or file path
    baud: int = SERIAL_DEFAULT_BAUD
    protocol: str = "auto"


def _split_query(rest: str) -> tuple[str, dict[str, str]]:
    target, _, query = rest.partition("?")
    opts = {k: v[-1] for k, v in parse_qs(query, keep_blank_values=True).items()}
    return target, opts


def parse_gnss_url(url: str) -> GnssUrl:
    """``serial:///dev/ttyACM0?baud=115200`` | ``tcp://HOST:PORT`` | ``file://PATH`` (+ ``proto=``)."""
    for kind in ("serial", "tcp", "file"):
        prefix = f"{kind}://"
        if url.startswith(prefix):
            target, opts = _split_query(url[len(prefix):])
            break
    else:
        raise SourceUrlError(f"--gnss {url!r}: expected serial:///dev/ttyACM0?baud=115200, tcp://HOST:PORT or file://PATH")
    unknown = set(opts) - {"baud", "proto"}
    if unknown:
        raise SourceUrlError(f"--gnss {url!r}: unknown option(s) {sorted(unknown)} (known: baud, proto)")
    proto = opts.get("proto", "auto")
    if proto not in PROTOCOLS:
        raise SourceUrlError(f"--gnss {url!r}: proto must be one of {PROTOCOLS}")
    if not target:
        raise SourceUrlError(f"--gnss {url!r}: no {'device' if kind == 'serial' else 'address' if kind == 'tcp' else 'file'} given")
    baud = SERIAL_DEFAULT_BAUD
    if "baud" in opts:
        try:
            baud = int(opts["baud"])
        except ValueError:
            raise SourceUrlError(f"--gnss {url!r}: baud must be an integer") from None
    if kind == "tcp":
        host, _, port = target.rpartition(":")
        if not host or not port.isdigit():
            raise SourceUrlError(f"--gnss {url!r}: expected tcp://HOST:PORT")
    if kind == "file" and target.lower().endswith((".csv", ".parquet")):
        # a drive table, not a receiver's stream: every line was rejected as "non-NMEA" and the session sat in init
        raise SourceUrlError(f"--gnss {url!r}: a {target.rsplit('.', 1)[-1]} table is a drive folder's, not a receiver log: "
                             "`rtkdr run` its folder, or give an NMEA/UBX log (file://gnss.nmea)")
    return GnssUrl(kind, target, baud, proto)


@dataclass(frozen=True)
class CanUrl:
    kind: str  # bus | file
    interface: str = ""
    channel: str = ""
    path: str = ""
    options: tuple[tuple[str, Any], ...] = ()  # python-can Bus keyword arguments from the URL's query

    @property
    def bus_kwargs(self) -> dict[str, Any]:
        return dict(self.options)


def _option_value(text: str) -> Any:
    """A URL option as python-can wants it: int, float, bool (true/false) or the text."""
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def parse_bus_url(url: str, option: str = "--can") -> CanUrl:
    """``INTERFACE:CHANNEL[?key=value&...]`` -> a python-can bus; the options go to ``can.Bus`` as keywords.

    E.g. ``socketcan:can0?bitrate=500000``, ``pcan:PCAN_USBBUS1?bitrate=500000``,
    ``udp_multicast:239.74.163.2?port=43113``, ``virtual:car?preserve_timestamps=true``.
    """
    interface, sep, rest = url.partition(":")
    channel, _, query = rest.partition("?")
    if not sep or not interface or not channel or "/" in interface:
        raise SourceUrlError(f"{option} {url!r}: expected socketcan:can0, virtual:NAME or INTERFACE:CHANNEL[?bitrate=500000]"
                             + (" or file://can.log" if option == "--can" else ""))
    opts = []
    for k, v in parse_qs(query, keep_blank_values=True).items():
        if not k.isidentifier():
            raise SourceUrlError(f"{option} {url!r}: option {k!r} is not a python-can keyword")
        opts.append((k, _option_value(v[-1])))
    for reserved in ("interface", "channel"):
        if reserved in dict(opts):
            raise SourceUrlError(f"{option} {url!r}: give the {reserved} before '?', not as an option")
    return CanUrl("bus", interface=interface, channel=channel, options=tuple(opts))


def open_bus(spec: CanUrl):
    """``can.Bus`` for a parsed URL (raises python-can's errors, OSError, ValueError, TypeError on bad options)."""
    import can

    return can.Bus(interface=spec.interface, channel=spec.channel, **spec.bus_kwargs)


def parse_can_url(url: str) -> CanUrl:
    """``socketcan:can0`` | ``virtual:NAME`` | ``INTERFACE:CHANNEL[?opts]`` (python-can) | ``file://PATH``."""
    if url.startswith("file://"):
        path = url[len("file://"):]
        if not path:
            raise SourceUrlError(f"--can {url!r}: no file given")
        return CanUrl("file", path=path)
    return parse_bus_url(url, "--can")


# ---------------------------------------------------------------------------- file replay order
RANK_YAW, RANK_IMU, RANK_WHEELS, RANK_GNSS = 0, 1, 2, 3  # run_drive's merge order on equal times


def merge_rank(rec: Any) -> int:
    if isinstance(rec, GnssFix):
        return RANK_GNSS
    if isinstance(rec, YawRate):
        return RANK_YAW
    if isinstance(rec, Imu):
        return RANK_IMU
    return RANK_WHEELS


def _rank_ties(records):
    """Records of one log with equal time stamps in run_drive's merge order (yaw rate, IMU, wheels).

    A log may stamp a wheel frame and a yaw frame with the same microsecond in
    either order; ``rtkdr run`` merges yaw rate first, so the replay does too.
    """
    batch: list = []
    for r in records:
        if batch and r.t_s != batch[0].t_s:
            batch.sort(key=merge_rank)  # stable: same-kind records keep the log's order
            yield from batch
            batch = []
        batch.append(r)
    batch.sort(key=merge_rank)
    yield from batch


class OrderedGate:
    """Lets several file sources deliver in one global time order (run_drive's merge order).

    Each source posts the key ``(t_s, rank)`` of its next record and waits
    until that key is the smallest of all sources' next keys (a source that
    has not posted yet is waited for; an ended one no longer counts). So two
    log files replayed by two threads reach the queue exactly as
    ``heapq.merge`` would order them, and a file session reproduces ``rtkdr run``.
    """

    def __init__(self, n: int):
        self._heads: list[tuple[float, int] | None] = [None] * n
        self._ended = [False] * n
        self._cond = threading.Condition()

    def wait_turn(self, i: int, key: tuple[float, int], stop: threading.Event) -> bool:
        with self._cond:
            self._heads[i] = key
            self._cond.notify_all()
            while not stop.is_set():
                others = [(h, j) for j, h in enumerate(self._heads) if j != i and not self._ended[j]]
                if all(h is not None for h, _ in others) and all((key, i) < (h, j) for h, j in others):  # type: ignore[operator]
                    return True
                self._cond.wait(CAN_RECV_TIMEOUT_S)
            return False

    def delivered(self, i: int) -> None:
        """Record ``i``'s head went out: the others wait for its next key."""
        with self._cond:
            self._heads[i] = None

    def end(self, i: int) -> None:
        with self._cond:
            self._ended[i] = True
            self._heads[i] = None
            self._cond.notify_all()

# ---------------------------------------------------------------------------- base
@dataclass
class _Counters:
    state: SourceState = SourceState.RECONNECTING
    connects: int = 0
    disconnects: int = 0
    received: int = 0
    items: int = 0
    ignored: int = 0
    last_rx: float = -math.inf  # loop clock
    last_error: str = ""
    win_start: float = math.nan
    win_count: int = 0
    rate_hz: float = 0.0
    extra_rejects: dict[str, int] = field(default_factory=dict)
    connected_at: float = -math.inf  # loop clock
    last_item_rx: float = -math.inf  # loop clock: last fix handed on
    last_bad_rx: float = -math.inf  # loop clock: last corrupt input seen
    corrupt: int = 0


class _Source(threading.Thread):
    """A daemon-free worker thread: ``stop()`` sets the event, ``join()`` waits; nothing outlives the loop."""

    def __init__(self, name: str, url: str, clock: Clock, timing: SourceTiming):
        super().__init__(name=f"rtkdr-live-{name}", daemon=False)
        self.source_name = name
        self.url = url
        self.clock = clock
        self.timing = timing
        self.stop_event = threading.Event()
        self.c = _Counters()
        self.report = ReadReport(f"{name} {url}")
        self._lock = threading.Lock()
        self.degradable = False  # GNSS: garbage on the line is a state of its own (degraded)

    def stop(self) -> None:
        self.stop_event.set()

    # -- bookkeeping shared by the subclasses
    def _connected(self) -> None:
        with self._lock:
            self.c.connects += 1
            self.c.state = SourceState.CONNECTED
            self.c.last_error = ""
            self.c.connected_at = self.clock.monotonic()

    def _lost(self, exc: BaseException | str) -> None:
        with self._lock:
            if self.c.state == SourceState.CONNECTED or self.c.state == SourceState.FLOOD:
                self.c.disconnects += 1
            self.c.state = SourceState.RECONNECTING
            self.c.last_error = str(exc)[:200]

    def _rx(self, n: int) -> None:
        now = self.clock.monotonic()
        with self._lock:
            self.c.received += n
            self.c.last_rx = now
            if math.isnan(self.c.win_start):
                self.c.win_start = now
            self.c.win_count += n
            self._roll(now)

    def _roll(self, now: float) -> None:
        dt = now - self.c.win_start
        if dt >= RATE_WINDOW_S:
            self.c.rate_hz = self.c.win_count / dt
            self.c.win_start = now
            self.c.win_count = 0

    def _backoff(self, attempt: int) -> bool:
        """Wait before reconnect attempt ``attempt`` (0, 1, ...): min * 2^attempt, capped; False if stopped."""
        wait = min(self.timing.reconnect_max_s, self.timing.reconnect_min_s * (2.0 ** min(attempt, 30)))
        return not self.stop_event.wait(wait)

    def snapshot(self, silence_timeout_s: float, flood_fps: float | None = None) -> SourceStatus:
        now = self.clock.monotonic()
        with self._lock:
            c = self.c
            if not math.isnan(c.win_start):
                self._roll(now)
            age = now - c.last_rx
            state = c.state
            if state == SourceState.CONNECTED or state == SourceState.FLOOD:
                if age > silence_timeout_s:
                    state = SourceState.SILENT
                elif self.degradable and (now - c.last_bad_rx < DEGRADED_HOLD_S
                                          or now - max(c.last_item_rx, c.connected_at) > NO_FIX_DEGRADED_S):
                    state = SourceState.DEGRADED  # bytes come, but garbage or no fix in them
                elif flood_fps is not None and c.rate_hz > flood_fps:
                    state = SourceState.FLOOD
                else:
                    state = SourceState.CONNECTED
            rejected = dict(self.report.rejected)
            for k, v in c.extra_rejects.items():
                rejected[k] = rejected.get(k, 0) + v
            return SourceStatus(
                name=self.source_name, url=self.url, state=state, connects=c.connects, disconnects=c.disconnects,
                received=c.received, items=c.items, ignored=c.ignored, age_s=age, frame_rate_hz=c.rate_hz,
                last_error=c.last_error, rejected=rejected,
            )


# ---------------------------------------------------------------------------- GNSS
class _Transport:
    """read() -> bytes (b'' = nothing yet); raises EOFError at the end / on a closed peer, OSError on faults."""

    def read(self) -> bytes:  # pragma: no cover - interface
        raise NotImplementedError

    def close(self) -> None:  # pragma: no cover - interface
        raise NotImplementedError


class _SerialTransport(_Transport):
    def __init__(self, path: str, baud: int, timeout_s: float):
        import serial  # pyserial: imported here so the rest of rtkdr does not need it

        self._errors = (serial.SerialException, OSError)
        try:
            self.port = serial.serial_for_url(path, baudrate=baud, timeout=timeout_s)
        except serial.SerialException as exc:
            raise OSError(str(exc)) from exc

    def read(self) -> bytes:
        try:
            waiting = self.port.in_waiting
            return self.port.read(max(1, min(waiting, READ_CHUNK_BYTES)))
        except self._errors as exc:  # unplugged: "device reports readiness to read but returned no data", EIO
            raise OSError(str(exc)) from exc

    def write(self, data: bytes) -> None:
        try:
            self.port.write(data)
        except self._errors as exc:
            raise OSError(str(exc)) from exc

    def close(self) -> None:
        try:
            self.port.close()
        except self._errors:
            pass  # closing a port that is already gone: nothing left to release


class _TcpTransport(_Transport):
    def __init__(self, hostport: str, timeout_s: float, connect_timeout_s: float = 2.0):
        host, _, port = hostport.rpartition(":")
        self.sock = socket.create_connection((host.strip("[]"), int(port)), timeout=connect_timeout_s)
        self.sock.settimeout(timeout_s)

    def read(self) -> bytes:
        try:
            data = self.sock.recv(READ_CHUNK_BYTES)
        except socket.timeout:
            return b""
        if not data:
            raise EOFError("connection closed by the peer")
        return data

    def write(self, data: bytes) -> None:
        self.sock.sendall(data)

    def close(self) -> None:
        self.sock.close()


class GnssSource(_Source):
    """GNSS receiver bytes -> GnssFix (and UBX ESF records) -> ``sink(record, t_rx_perf_s)``."""

    def __init__(self, url: str, sink: Callable[[Any, float], None], clock: Clock, timing: SourceTiming,
                 context: ReaderContext, pacer: Pacer | None = None):
        super().__init__("gnss", url, clock, timing)
        self.degradable = True
        self._current: GnssStreamParser | None = None
        self._tr: _Transport | None = None  # the open transport (RTCM corrections are written to it)
        self._wlock = threading.Lock()
        self.bytes_written = 0
        self.spec = parse_gnss_url(url)
        self.sink = sink
        self.context = context
        self.pacer = pacer if self.spec.kind == "file" else None  # a live stream comes at its own pace
        self.gate: OrderedGate | None = None  # set by the loop when two file sources replay together
        self.gate_index = 0
        if self.spec.kind == "file" and not Path(self.spec.target).is_file():
            raise SourceUrlError(f"--gnss {url!r}: no such file")

    def _parser(self) -> GnssStreamParser:
        # one parser per connection: a reconnect starts a new byte stream (half a sentence is never joined)
        prev = self._current
        self._current = GnssStreamParser(self.report.source, self.report, self.context, self.spec.protocol)
        if prev is not None:
            # the same receiver after a replug: its geoid separation holds until the new stream's first GGA gives
            # one (without it the outputs between reconnect and that GGA wrote the ellipsoidal height as MSL: 32 m)
            self._current.geoid_sep_m = prev.geoid_sep_m
        return self._current

    def write(self, data: bytes) -> bool:
        """Write to the receiver (RTCM corrections); False if it is not connected now or the write failed."""
        with self._wlock:
            tr = self._tr
            if tr is None:
                return False
            try:
                tr.write(data)  # type: ignore[attr-defined]
            except OSError:
                return False  # the reader thread sees the fault too and reconnects
            self.bytes_written += len(data)
            return True

    @property
    def geoid_sep_m(self) -> float:
        """The receiver's latest geoid separation (nan until it gave one)."""
        p = self._current
        return p.geoid_sep_m if p is not None else math.nan

    def _check_corrupt(self) -> None:
        n = sum(v for k, v in self.report.rejected.items() if any(m in k for m in CORRUPT_MARKERS))
        if n != self.c.corrupt:
            with self._lock:
                self.c.corrupt = n
                self.c.last_bad_rx = self.clock.monotonic()

    def _deliver(self, records: list, t_rx: float) -> None:
        self._check_corrupt()
        for r in records:
            if self.gate is not None and not self.gate.wait_turn(self.gate_index, (r.t_s, merge_rank(r)), self.stop_event):
                return
            if self.pacer is not None and not self.pacer.wait_until(r.t_s, self.stop_event):
                return
            self.sink(r, t_rx)
            if self.gate is not None:
                self.gate.delivered(self.gate_index)
            with self._lock:  # counted once queued: "items >= n" means the first n are in the loop's queue
                if isinstance(r, GnssFix):
                    self.c.items += 1
                    self.c.last_item_rx = self.clock.monotonic()
                if self.pacer is not None:
                    # a paced file is read in large chunks and handed on fix by fix: it is "receiving" as it hands
                    # on (it read as "gnss silent" on 24 of 30 status lines of a --speed 1 replay)
                    self.c.last_rx = self.clock.monotonic()

    def run(self) -> None:
        if self.spec.kind == "file":
            self._run_file()
            return
        attempt = 0
        while not self.stop_event.is_set():
            try:
                if self.spec.kind == "serial":
                    tr: _Transport = _SerialTransport(self.spec.target, self.spec.baud, self.timing.epoch_idle_s)
                else:
                    tr = _TcpTransport(self.spec.target, self.timing.epoch_idle_s)
            except (OSError, ValueError) as exc:
                # e.g. a device that does not exist (yet): the OS error and the path, then retry with backoff
                self._lost(f"cannot open: {exc}")
                if not self._backoff(attempt):
                    break
                attempt += 1
                continue
            self._connected()
            attempt = 0
            parser = self._parser()
            with self._wlock:
                self._tr = tr
            try:
                self._pump(tr, parser)
            except (OSError, EOFError) as exc:
                self._lost(exc)
            finally:
                with self._wlock:
                    self._tr = None
                tr.close()
                self._deliver(parser.finish(), time.perf_counter())

    def _pump(self, tr: _Transport, parser: GnssStreamParser) -> None:
        last_byte = time.monotonic()
        open_epoch = False
        while not self.stop_event.is_set():
            data = tr.read()
            t_rx = time.perf_counter()
            if data:
                self._rx(len(data))
                last_byte = time.monotonic()
                self._deliver(parser.feed(data), t_rx)
                open_epoch = True
            elif open_epoch and time.monotonic() - last_byte >= self.timing.epoch_idle_s:
                # the burst is over: close the epoch now (wall time: this is about bytes on the wire)
                self._deliver(parser.idle(), t_rx)
                open_epoch = False

    def _run_file(self) -> None:
        parser = self._parser()
        try:
            with open(self.spec.target, "rb") as f:
                self._connected()
                while not self.stop_event.is_set():
                    data = f.read(READ_CHUNK_BYTES)
                    if not data:
                        break
                    self._rx(len(data))
                    self._deliver(parser.feed(data), time.perf_counter())
            if not self.stop_event.is_set():
                self._deliver(parser.finish(), time.perf_counter())
        except OSError as exc:
            self._lost(exc)
            return
        finally:
            if self.gate is not None:
                self.gate.end(self.gate_index)
        with self._lock:
            self.c.state = SourceState.ENDED


# ---------------------------------------------------------------------------- CAN
@dataclass(frozen=True)
class CanFrame:
    """A mapped frame as the bus gave it (decoded by the loop thread with the [can] map)."""

    t_s: float
    frame_id: int
    is_extended: bool
    data: bytes


DUPLICATE_PATTERN_FRAMES = 64  # frames over which the share of copies is judged
DUPLICATE_PATTERN_SHARE = 0.25  # copies at least this share of them: the bus delivers frames twice, copies dropped
DUPLICATE_PATTERN_MIN = 16  # ... judged over at least this many (the first copies of a bridged bus go through)


class CanSource(_Source):
    """python-can bus (or a CAN log file) -> ``sink(CanFrame | record, t_rx_perf_s)``."""

    def __init__(self, url: str, sink: Callable[[Any, float], None], clock: Clock, timing: SourceTiming,
                 mapped_ids: frozenset[int], context: ReaderContext | None = None, pacer: Pacer | None = None,
                 duplicate_window_s: float = 0.002):
        super().__init__("can", url, clock, timing)
        self.spec = parse_can_url(url)
        # a bridged or doubly-connected bus delivers each frame twice, microseconds apart: the second copy (same id,
        # same data, within this window of bus time, or half the id's own period if that is longer) is dropped and
        # counted; 0 = keep every frame
        self.duplicate_window_s = duplicate_window_s
        self._last_frame: dict[int, tuple[float, bytes]] = {}
        self._period: dict[int, float] = {}  # each id's frame period (running average of the kept frames' gaps) [s]
        self._copies: deque[bool] = deque(maxlen=DUPLICATE_PATTERN_FRAMES)  # recent frames: a copy of the one before?
        self.duplicates = 0
        self.sink = sink
        self.ids = mapped_ids
        self.context = context
        self.pacer = pacer if self.spec.kind == "file" else None
        self.gate: OrderedGate | None = None
        self.gate_index = 0
        if self.spec.kind == "file" and not Path(self.spec.path).is_file():
            raise SourceUrlError(f"--can {url!r}: no such file")

    def _open_bus(self):
        return open_bus(self.spec)

    def run(self) -> None:
        if self.spec.kind == "file":
            self._run_file()
            return
        import can

        attempt = 0
        while not self.stop_event.is_set():
            try:
                bus = self._open_bus()
            except (can.CanError, OSError, ValueError, TypeError, ImportError) as exc:
                # not up yet at boot, unplugged adapter, a wrong option: said in the status, retried with backoff
                self._lost(f"cannot open {self.spec.interface}:{self.spec.channel}: {type(exc).__name__}: {exc}")
                if not self._backoff(attempt):
                    break
                attempt += 1
                continue
            self._connected()
            attempt = 0
            try:
                self._pump(bus)
            except (can.CanError, OSError) as exc:
                self._lost(exc)
            finally:
                bus.shutdown()

    def _pump(self, bus) -> None:
        ids = self.ids
        stop = self.stop_event
        while not stop.is_set():
            msg = bus.recv(timeout=CAN_RECV_TIMEOUT_S)
            if msg is None:
                continue
            t_rx = time.perf_counter()
            self._rx(1)
            if msg.is_error_frame:
                self.report.reject("error frame")
                continue
            if msg.arbitration_id not in ids:
                with self._lock:
                    self.c.ignored += 1  # not in the [can] map: counted, never queued
                continue
            if msg.is_remote_frame:
                self.report.reject("remote frame (no data)")
                continue
            t_s, data = float(msg.timestamp), bytes(msg.data)
            if self._duplicate(msg.arbitration_id, t_s, data):
                continue
            self.sink(CanFrame(t_s, msg.arbitration_id, bool(msg.is_extended_id), data), t_rx)
            with self._lock:  # counted once queued (see GnssSource._deliver)
                self.c.items += 1

    def _duplicate(self, frame_id: int, t_s: float, data: bytes) -> bool:
        """The same id and data as this id's previous frame, within the window of bus time (counted).

        The window is duplicate_window_s, or half the id's measured period when that is longer: a copy stamped on
        receipt (udp_multicast, a loaded host) can trail its original by several ms, while the next real frame of
        a 100 Hz id comes 10 ms later (measured in a netns: a 2 ms window let 28 of 498 copies through)."""
        prev = self._last_frame.get(frame_id)
        if self.duplicate_window_s <= 0:
            return False
        period = self._period.get(frame_id, 0.0)
        window = max(self.duplicate_window_s, 0.5 * period)
        copy = prev is not None and prev[1] == data and abs(t_s - prev[0]) <= window
        self._copies.append(copy)
        # dropped only while copies are the pattern (a bridged bus: every other frame): an adapter that hands over
        # two real frames of an unchanged signal at once (USB batches) now and then keeps both
        if copy and sum(self._copies) >= DUPLICATE_PATTERN_SHARE * max(len(self._copies), DUPLICATE_PATTERN_MIN):
            with self._lock:
                self.duplicates += 1  # the window runs from the first copy: a third copy is a duplicate too
            return True
        if prev is not None and t_s > prev[0]:
            gap = t_s - prev[0]
            self._period[frame_id] = gap if period == 0.0 else period + 0.1 * (min(gap, 2.0 * period) - period)
        self._last_frame[frame_id] = (t_s, data)
        return False

    def _run_file(self) -> None:
        from rtkdr.io.readers.registry import open_reader

        assert self.context is not None
        records = open_reader(Path(self.spec.path), kind="can", report=self.report, context=self.context)
        try:
            self._connected()
            for rec in _rank_ties(records):
                if self.stop_event.is_set():
                    break
                if self.gate is not None and not self.gate.wait_turn(self.gate_index, (rec.t_s, merge_rank(rec)), self.stop_event):
                    break
                if self.pacer is not None and not self.pacer.wait_until(rec.t_s, self.stop_event):
                    break
                self._rx(1)
                self.sink(rec, time.perf_counter())
                with self._lock:
                    self.c.items += 1
                if self.gate is not None:
                    self.gate.delivered(self.gate_index)
        except (OSError, DriveFormatError) as exc:
            self._lost(exc)
            return
        finally:
            records.close()  # a stop mid-file closes the log now, not at garbage collection
            if self.gate is not None:
                self.gate.end(self.gate_index)
        with self._lock:
            self.c.state = SourceState.ENDED
