"""The real-time loop: sources -> one bounded queue -> the estimator thread -> outputs.

Threads: one per source (GNSS, CAN) and the NMEA server's accept thread
produce; the *estimator thread* alone touches the :class:`~rtkdr.core.Engine`
(single-threaded by design), the CAN decoder, the outputs and the recorder.

Order and time. Items are processed in arrival order; the engine works on
*sample* times (receiver UTC for fixes, bus timestamps for CAN). Inputs that
arrive late or out of order are handled, never fatal:

* a speed sample not newer than the last step is dropped and counted
  ("wheel: not newer than the last step");
* a GNSS fix is queued by the engine until the speed sensor has passed its
  time of validity (normal: a receiver delivers a fix 20-100 ms after its time,
  so it usually arrives after a later speed step: counted in
  ``LiveStatus.late_fixes``, not an event; the engine places it in time with
  its pose history);
* a fix older than the engine's pose history is refused by the engine and
  counted (``engine: fix older than the pose history``);
* a yaw-rate/IMU sample is used as it comes (the engine keeps the latest).

So a session whose inputs arrive in time order -- a replay feeder that
delivers in time order, as the tests do -- gives exactly ``run_drive``'s
samples in ``run_drive``'s order, hence the same track.

Queue. Bounded (``queue_max``): when full, the oldest CAN frame is dropped
first (a newer one carries the same signals), a GNSS fix only if there is no
frame to drop; every drop is counted. A ``file://`` source waits for room
instead (a log replayed faster than the estimator loses nothing). CAN frames of ids the ``[can]`` map
does not use are dropped before the queue, in the CAN thread (counted as
``ignored``), so a flood of them never evicts a frame rtkdr needs.

Health. Every ``HEALTH_PERIOD_S`` the estimator thread derives each source's
state (connected / reconnecting / silent after ``silence_timeout_s`` / flood
above ``flood_fps`` / degraded / ended) and the fault tags of :class:`LiveStatus`.

Never silent. Outputs come with the wheel-speed steps; when there has been
no step for ``heartbeat_s`` (CAN silent, unplugged, not configured) the loop
publishes a *heartbeat* on every output at that fixed rate: the last GNSS fix
(if younger than ``gnss_only_max_age_s``) as the position with mode
``gnss-only``, or no position (mode init), and the source states, so a
consumer sees ``CAN_STATE = silent`` while it lasts. Heartbeats are not
steps: they are not in the record's track.csv (a replay has no step there).
"""

from __future__ import annotations

import datetime as dt
import math
import threading
import time
from collections import Counter, deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

from rtkdr.compiled import new_engine
from rtkdr.core import Calibration, Params
from rtkdr.core.types import GnssFix, GnssPosition, Mode, StepOutput, WheelSpeed, WheelSpeeds, WheelTicks
from rtkdr.io.errors import ReadReport
from rtkdr.io.projection import Plane, crs_for_drive
from rtkdr.io.readers.can import CanDecoder
from rtkdr.io.readers.canmap import CanMap
from rtkdr.io.readers.context import ReaderContext
from rtkdr.live.gaps import CanGapGuard
from rtkdr.live.clock import HOST_CLOCK_HOLD_FIXES, Clock, HostClockCheck, HostClockState, Pacer, RealClock
from rtkdr.live.outputs import MODE_GNSS_ONLY, CanOutput, NmeaServer, OutputFix, nmea_sentences
from rtkdr.live.plumbing import QUEUE_POLL_S, InputQueue, _gga_only, _NotConfigured, _output_errors, _output_faults  # noqa: F401
from rtkdr.live.record import Recorder
from rtkdr.live.sources import CanFrame, CanSource, GnssSource, OrderedGate, SourceTiming
from rtkdr.live.status import UNHEALTHY, CorrectionStatus, LiveStatus, SourceState, SourceStatus
from rtkdr.live.trust import HOST_CLOCK_CODES, HOST_CLOCK_OFF, Trust, assess, engine_flags

if TYPE_CHECKING:
    from rtkdr.io.calib import CalibrationStd

HEALTH_PERIOD_S = 0.05  # wall time between health checks of the estimator thread
LATENCY_WINDOW = 4096  # recent steps kept for the status' latency percentiles
SPEED_TYPES = (WheelSpeed, WheelSpeeds, WheelTicks)
GAP_DROP = "gnss: fix inside a CAN gap (no dead reckoning to place it by)"
OUTPUT_BURST = 10.0  # outputs the cap lets through back to back before it limits to max_output_hz


@dataclass(frozen=True)
class LiveConfig:
    """Everything a live session needs (the CLI builds it; tests build it directly).

    gnss_url / can_url: see :mod:`rtkdr.live.sources` (None: not configured).
    can_map: the drive.toml ``[can]`` map (DBC path inside); needed for a CAN bus or log.
    can_bus_name: the ``[can]`` channel the live bus stands for (default: the map's ``channel``).
    origin_deg: (lat, lon) centre of the TM plane; None: the first fix.
    speed: file sources' pace (1 = real time, N = N times faster, 0 = as fast as possible).
    silence_timeout_s: a source with nothing for this long is ``silent``.
    flood_fps: CAN frames per second above which the bus is ``flood``.
    queue_max: input queue bound (items).
    reconnect_min_s / reconnect_max_s: reconnect backoff, doubling from min to max.
    epoch_idle_s: a GNSS byte gap this long closes the open epoch.
    nmea_every: NMEA sentences every N steps (1 = every step).
    date: UTC date for NMEA without RMC/ZDA (default: the host's UTC date at start).
    """

    gnss_url: str | None = None
    can_url: str | None = None
    can_map: CanMap | None = None
    params: Params = field(default_factory=Params)
    calibration: Calibration | None = None
    calib_file: Path | None = None
    origin_deg: tuple[float, float] | None = None
    can_out: str | None = None
    nmea_out: str | None = None
    record_dir: Path | None = None
    can_bus_name: str | None = None
    speed: float = 1.0
    silence_timeout_s: float = 0.5
    flood_fps: float = 5000.0
    queue_max: int = 4096
    reconnect_min_s: float = 0.05
    reconnect_max_s: float = 2.0
    epoch_idle_s: float = 0.03
    nmea_every: int = 1
    date: dt.date | None = None
    vehicle: dict[str, Any] | None = None  # drive.toml [vehicle] of the session (copied into the record)
    heartbeat_s: float = 0.1  # no step for this long (loop clock): publish a heartbeat at this period; 0 = off
    gnss_only_max_age_s: float = 2.0  # a heartbeat carries the last fix as position while it is this young
    ntrip_url: str | None = None  # ntrip://user:pass@caster:2101/MOUNT (rtkdr.live.ntrip)
    foxglove_url: str | None = None  # ws://127.0.0.1:8765: the live map (rtkdr.live.foxglove_out)
    gga_every_s: float = 10.0  # GGA upload to the caster (VRS); 0 = never
    corrections_max_age_s: float = 10.0  # older corrections are reported stale
    host_clock_tolerance_s: float = 0.25  # bus time at a fix's arrival minus its time beyond this: the host clock is off
    host_clock_correct: bool = True  # off: fix times moved onto the bus clock (said once); False: outputs untrusted
    max_output_hz: float = 200.0  # outputs per second of sample time at most (burst OUTPUT_BURST); 0 = no cap
    can_gap_s: float = 0.5  # a fix stamped this far past the newest bus time waits for the bus (rtkdr.live.gaps)
    duplicate_window_s: float = 0.002  # a CAN frame with the id and data of one this close before it is dropped


class LiveLoop:
    """A live session. ``start()``, then ``status()`` at any time, ``stop()`` to end (flushes the record)."""

    def __init__(self, cfg: LiveConfig, clock: Clock | None = None,
                 on_output: Callable[[StepOutput, OutputFix], None] | None = None,
                 on_heartbeat: Callable[[OutputFix], None] | None = None):
        self.cfg = cfg
        self.clock = clock or RealClock()
        self.on_output = on_output
        self.on_heartbeat = on_heartbeat
        self.extra_outputs: list[Any] = []  # objects with publish(OutputFix) and close() (gpsd, Foxglove)
        self._stop = threading.Event()
        self._drops: Counter = Counter()
        self._events: Counter = Counter()
        self._lock = threading.Lock()  # guards drops/events/snapshot fields read by status()
        self.queue = InputQueue(cfg.queue_max, self._drops, self._lock)
        # compiled when built (make fast), same outputs; fusion.method = graph: the causal factor graph around it
        self.engine = new_engine(cfg.params, cfg.calibration)
        self.calibration_start = self.engine.calibration()
        self.plane: Plane | None = None
        self._plane_srs: str | None = None
        self.steps = 0
        self.outputs = 0
        self._last_step_t = -math.inf
        self._last_fix: GnssFix | None = None
        self._last_fix_wall = -math.inf  # loop clock (a ManualClock in tests) from here on
        self._last_out_wall = self.clock.monotonic()
        self.heartbeats = 0
        self.late_fixes = 0
        self.corrections = None  # rtkdr.live.ntrip.NtripClient when --ntrip is given
        self._latency_s: deque[float] = deque(maxlen=LATENCY_WINDOW)
        self.host_clock = HostClockCheck(cfg.host_clock_tolerance_s, cfg.host_clock_correct)
        self.messages: deque[str] = deque(maxlen=64)  # said once each (the CLI prints and pops them)
        self._bus_t = -math.inf  # newest CAN bus time processed (the host clock, SocketCAN stamps)
        self._bus_wall = -math.inf  # loop clock then
        self._out_tokens = OUTPUT_BURST  # the output cap's bucket (sample time)
        self._out_t = -math.inf
        self.outputs_capped = 0  # steps not published for the cap (they are in the record)
        self.untrusted_outputs = 0
        self._engine_faults: tuple[str, ...] = ()
        self._held_fixes: list[GnssFix] = []  # the first fixes, until the host clock is judged
        self._hold_released = False  # the first fixes held without a bus went on (no second hold)
        self._live_bus = cfg.can_url is not None and not cfg.can_url.startswith("file:")  # a log replays in its own order
        self.gap_guard = CanGapGuard(cfg.can_gap_s if self._live_bus else 0.0)
        self.latencies_s: list[float] | None = None  # all of them, when a benchmark asks (enable_latency_log)
        self._state = self.engine.state()
        self._error = ""
        self._health_t = 0.0
        self._gnss_state = SourceState.NOT_CONFIGURED
        self._can_state = SourceState.NOT_CONFIGURED
        self._faults: tuple[str, ...] = ()
        self._engine_rej: dict[str, int] = {}
        self._progress = threading.Condition()
        # --- decoding ---
        self.decoder: CanDecoder | None = None
        self.decode_report = ReadReport("can decode")
        if cfg.can_map is not None:
            self.decoder = CanDecoder(cfg.can_map, self.decode_report)
        self._bus_name = cfg.can_bus_name or (cfg.can_map.channel if cfg.can_map is not None else None)
        # --- sources ---
        timing = SourceTiming(cfg.reconnect_min_s, cfg.reconnect_max_s, cfg.epoch_idle_s)
        pacer = Pacer(self.clock, cfg.speed)
        date = cfg.date or dt.datetime.now(dt.timezone.utc).date()
        ctx = ReaderContext(date=date, can_map=cfg.can_map)
        self.gnss_source: GnssSource | None = None
        self.can_source: CanSource | None = None
        if cfg.gnss_url:
            self.gnss_source = GnssSource(cfg.gnss_url, self._put_gnss, self.clock, timing, ctx, pacer)
        if cfg.can_url:
            if self.decoder is None:
                raise ValueError("a CAN source needs the [can] map (--drive-config drive.toml with a [can] table)")
            self.can_source = CanSource(cfg.can_url, self._put_can, self.clock, timing, self.decoder.ids, ctx, pacer,
                                        duplicate_window_s=cfg.duplicate_window_s)
        if cfg.ntrip_url:
            from rtkdr.live.ntrip import NtripClient

            if self.gnss_source is None or self.gnss_source.spec.kind == "file":
                raise ValueError("--ntrip needs a receiver to write the corrections to: --gnss serial://... or tcp://...")
            self.corrections = NtripClient(
                cfg.ntrip_url, self.gnss_source.write, self.clock, cfg.gga_every_s, _gga_only,
                reconnect_min_s=max(cfg.reconnect_min_s, 0.05), reconnect_max_s=max(cfg.reconnect_max_s, 1.0),
                silence_s=cfg.corrections_max_age_s,
            )
        if (self.gnss_source is not None and self.can_source is not None
                and self.gnss_source.spec.kind == "file" and self.can_source.spec.kind == "file"):
            # two logs replayed together: deliver in one time order, so the session reproduces rtkdr run
            gate = OrderedGate(2)
            self.gnss_source.gate, self.gnss_source.gate_index = gate, 1
            self.can_source.gate, self.can_source.gate_index = gate, 0
        # --- outputs (opened in start) ---
        self.can_out: CanOutput | None = None
        self.nmea: NmeaServer | None = None
        self.recorder: Recorder | None = None
        self._thread = threading.Thread(target=self._run, name="rtkdr-live-estimator", daemon=False)
        self._started = False
        self._stopped = False
        self.busy = False  # the estimator thread is processing an item it took off the queue

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> "LiveLoop":
        cfg = self.cfg
        try:
            if cfg.can_out:
                self.can_out = CanOutput(cfg.can_out)
            if cfg.nmea_out:
                self.nmea = NmeaServer(cfg.nmea_out)
            if cfg.foxglove_url:
                from rtkdr.live.foxglove_out import FoxgloveOutput

                self.extra_outputs.append(FoxgloveOutput(cfg.foxglove_url))
            if cfg.record_dir is not None:
                self.recorder = Recorder(cfg.record_dir, cfg.params, cfg.calib_file, vehicle=cfg.vehicle)
        except BaseException:
            self._close_outputs()
            raise
        if cfg.origin_deg is not None:
            self._make_plane(*cfg.origin_deg)
        self._started = True
        self._thread.start()
        for s in (self.gnss_source, self.can_source, self.corrections):
            if s is not None:
                s.start()
        return self

    def stop(self, timeout_s: float = 10.0) -> LiveStatus:
        """Stop the sources, drain what they queued, close outputs, flush the record; the final status."""
        if self._stopped:
            return self.status()
        self._stopped = True
        for s in (self.corrections, self.gnss_source, self.can_source):
            if s is not None:
                s.stop()
        for s in (self.corrections, self.gnss_source, self.can_source):
            if s is not None and s.is_alive():
                s.join(timeout_s)
        self._stop.set()
        if self._started:
            self._thread.join(timeout_s)
        self._close_outputs()
        return self.status()

    def _close_outputs(self) -> None:
        if self.recorder is not None:
            self.recorder.close(self._notes())
        if self.nmea is not None:
            self.nmea.close()
        if self.can_out is not None:
            self.can_out.close()
        for sink in self.extra_outputs:
            sink.close()

    def __enter__(self) -> "LiveLoop":
        return self.start()

    def __exit__(self, *exc: Any) -> None:
        self.stop()

    @property
    def running(self) -> bool:
        return self._thread.is_alive()

    def calibration(self) -> Calibration:
        """The calibration learned so far (read it after stop(): the engine is then idle)."""
        return self.engine.calibration()

    def calibration_std(self) -> "CalibrationStd":
        """The confidence of :meth:`calibration` (the Kalman fusion's 1-sigma at the last step; nan before any)."""
        from rtkdr.io.calib import CalibrationStd

        st = self._state
        if self.cfg.params.fusion.method != "ekf":
            return CalibrationStd()  # the paper's controllers report 0: no confidence to compare
        return CalibrationStd(st.yaw_offset_std_rps, st.wheel_scale_std)

    def enable_latency_log(self) -> None:
        """Keep every step's latency (benchmarks); the status keeps only the recent ones."""
        self.latencies_s = []

    # ------------------------------------------------------------------ producers (source threads)
    def _put_gnss(self, rec: Any, t_rx: float) -> None:
        item = ("gnss" if isinstance(rec, GnssFix) else "sample", t_rx, rec)
        src = self.gnss_source
        if src is not None and src.spec.kind == "file":
            self.queue.put_wait(item, src.stop_event)  # a log waits for the estimator; a live stream cannot
        else:
            self.queue.put(item)

    def _put_can(self, item: Any, t_rx: float) -> None:
        entry = ("frame" if isinstance(item, CanFrame) else "sample", t_rx, item)
        src = self.can_source
        if src is not None and src.spec.kind == "file":
            self.queue.put_wait(entry, src.stop_event)
        else:
            self.queue.put(entry)

    # ------------------------------------------------------------------ estimator thread
    def _run(self) -> None:
        q = self.queue
        try:
            while True:
                item = q.get(QUEUE_POLL_S)
                if item is not None:
                    self.busy = True
                    self._process(item)
                    self.busy = False
                    with self._progress:
                        self._progress.notify_all()
                now = time.monotonic()
                beat = self.clock.monotonic()
                if self.cfg.heartbeat_s > 0 and beat - self._last_out_wall >= self.cfg.heartbeat_s - 1e-9 and not self._stop.is_set():
                    self._heartbeat(beat)
                if item is None or now - self._health_t >= HEALTH_PERIOD_S:
                    self._health_t = now
                    self._health()
                if item is None and self._stop.is_set():
                    break  # the sources have stopped and the queue is drained
        except Exception as exc:  # noqa: BLE001 - the loop must report, not vanish
            # a bug, not an input problem (those are counted where they happen): keep it visible in the status
            with self._lock:
                self._error = f"{type(exc).__name__}: {exc}"
            raise
        finally:
            self._health()

    def _process(self, item: tuple) -> None:
        kind, t_rx, payload = item
        if kind == "frame":
            dec = self.decoder
            assert dec is not None
            f: CanFrame = payload
            if f.t_s > self._bus_t:
                self._bus_t = f.t_s
            self._bus_wall = self.clock.monotonic()
            gaps_before = self.gap_guard.dropped
            for g in self.gap_guard.frame(f.t_s):  # fixes held while the bus was silent (rtkdr.live.gaps)
                self._feed_gnss(g)
            if self.gap_guard.dropped != gaps_before:
                with self._lock:
                    self._drops[GAP_DROP] += self.gap_guard.dropped - gaps_before
            for rec in dec.decode(f.t_s, f.frame_id, f.is_extended, self._bus_name, f.data, "live frame"):
                self._sample(rec, t_rx)
        elif kind == "gnss":
            self._gnss(payload)
        else:
            self._sample(payload, t_rx)

    def _make_plane(self, lat0: float, lon0: float) -> None:
        crs = crs_for_drive(self.cfg.params.projection.crs, lat0, lon0)
        self.plane = Plane.from_crs(crs)
        self._plane_srs = crs.srs
        if self.recorder is not None:
            self.recorder.set_plane(crs.srs)  # on disk now: a record cut short still replays on this plane

    def _gnss(self, g: GnssFix) -> None:
        released = self._host_clock_gate(g)
        corr = self.host_clock.correction_s
        self._last_fix = g._replace(t_s=g.t_s + corr) if corr != 0.0 else g  # the heartbeats' position, even while
        self._last_fix_wall = self.clock.monotonic()  # the fix itself waits (host clock verdict, CAN gap)
        for h in released:
            h = h._replace(t_s=h.t_s + corr) if corr != 0.0 else h  # onto the bus clock (the record keeps it: a replay agrees)
            for sink in self.extra_outputs:
                if hasattr(sink, "gnss"):
                    sink.gnss(h)
            off = self.host_clock.verdict.state == HostClockState.OFF  # fixes a clock offset away: no gap to judge
            for x in ([h] if off else self.gap_guard.fix(h)):
                self._feed_gnss(x)

    def _host_clock_gate(self, g: GnssFix) -> list[GnssFix]:
        """The host clock judged on this fix; the fixes to go on now (the first ones wait for a verdict)."""
        if self.clock.monotonic() - self._bus_wall <= self.cfg.silence_timeout_s:  # the bus is live: its time is "now"
            hc = self.host_clock
            verdict = hc.observe(g.t_s, self._bus_t)
            if verdict.message:
                self.messages.append(verdict.message)
                with self._lock:
                    self._events[f"host clock {verdict.state.value}"] += 1
            if (verdict.state == HostClockState.UNKNOWN and abs(hc.last_lag_s) > hc.tolerance_s
                    and len(self._held_fixes) < HOST_CLOCK_HOLD_FIXES and not self._hold_released):
                # a fix that looks off waits for the verdict (at most a few): an engine started on fixes a second
                # off is damaged for the drive (measured: 2 m off after a -1 s host clock was corrected without this)
                self._held_fixes.append(g)
                return []
        elif (self._live_bus and self._bus_t == -math.inf and len(self._held_fixes) < HOST_CLOCK_HOLD_FIXES
              and not self._hold_released):
            self._held_fixes.append(g)  # no bus time yet to judge it by: the first few wait for the first frames
            return []
        self._hold_released = True
        held, self._held_fixes = self._held_fixes + [g], []
        return held

    def _feed_gnss(self, g: GnssFix) -> None:
        if self.plane is None:
            self._make_plane(g.lat_deg, g.lon_deg)
        assert self.plane is not None
        e, n = self.plane.to_grid(np.array([g.lat_deg]), np.array([g.lon_deg]))
        if g.t_s < self._last_step_t:
            self.late_fixes += 1  # the normal case (a receiver is 20-100 ms late): the engine places it in time
        self.engine.add_gnss(GnssPosition(t_s=g.t_s, east_m=float(e[0]), north_m=float(n[0]), up_m=g.height_m, fix=g.fix, h_std_m=g.h_std_m))
        if self.recorder is not None:
            self.recorder.gnss(g)

    def _sample(self, s: Any, t_rx: float) -> None:
        is_speed = isinstance(s, SPEED_TYPES)
        if is_speed and not s.t_s > self._last_step_t:
            with self._lock:
                self._drops["wheel: not newer than the last step"] += 1
            return
        if not is_speed and s.t_s == self._last_step_t:
            # bus order put a wheel frame before a yaw/IMU frame of the same stamp; run_drive merges yaw first
            with self._lock:
                self._events["yaw/IMU sample stamped like the step before it (a replay orders it first)"] += 1
        if self.recorder is not None:
            self.recorder.sample(s)
        out = self.engine.add(s)
        if out is None:
            return
        self._last_step_t = out.t_s
        self.steps += 1
        self._emit(out, t_rx)

    def _emit(self, out: StepOutput, t_rx: float) -> None:
        plane = self.plane
        if plane is not None and math.isfinite(out.east_m):
            lat_a, lon_a = plane.to_geodetic(np.array([out.east_m]), np.array([out.north_m]))
            lat, lon = float(lat_a[0]), float(lon_a[0])
            heading = float(plane.true_heading_deg(np.array([out.yaw_rad]), lat_a, lon_a)[0])
        else:
            lat = lon = heading = math.nan
        trust = self._trust(out.faults, out.status, out.speed_mps, out.h_std_m)
        o = self._output_fix(out.t_s, lat, lon, heading, out.speed_mps, trust.h_std_m, math.degrees(out.heading_std_rad),
                             out.mode, out.status, out.reverse, out.standstill, out.gnss_trusted, trust)
        self._engine_faults = engine_flags(out.faults)
        if self._under_cap(out.t_s):
            self._publish(o, nmea=self.steps % self.cfg.nmea_every == 0)
        else:
            self.outputs_capped += 1
        lat_s = time.perf_counter() - t_rx
        with self._lock:
            self._latency_s.append(lat_s)
        if self.latencies_s is not None:
            self.latencies_s.append(lat_s)
        if self.recorder is not None:
            self.recorder.step(out, lat, lon, heading)
        self.outputs += 1
        self._state = out
        if self.on_output is not None:
            self.on_output(out, o)

    def _trust(self, engine_faults: str, status: str, speed_mps: float, h_std_m: float) -> Trust:
        return assess(engine_faults, status, speed_mps, h_std_m, self.host_clock.verdict,
                      self._can_state in UNHEALTHY, self._gnss_state in UNHEALTHY)

    def _under_cap(self, t_s: float) -> bool:
        """The output cap (max_output_hz over sample time, a bucket of OUTPUT_BURST): True to publish this step."""
        rate = self.cfg.max_output_hz
        if rate <= 0:
            return True
        if math.isfinite(self._out_t) and t_s > self._out_t:
            self._out_tokens = min(OUTPUT_BURST, self._out_tokens + (t_s - self._out_t) * rate)
        self._out_t = max(self._out_t, t_s)
        if self._out_tokens >= 1.0:
            self._out_tokens -= 1.0
            return True
        return False

    def _output_fix(self, t_s, lat, lon, heading, speed, h_std, heading_std, mode, status, reverse, standstill,
                    trusted, trust: Trust) -> OutputFix:
        g = self._last_fix
        c = self.corrections
        if not trust.trusted:
            self.untrusted_outputs += 1
        return OutputFix(
            t_s=t_s, lat_deg=lat, lon_deg=lon, heading_deg=heading, speed_mps=speed, h_std_m=h_std,
            heading_std_deg=heading_std, mode=mode, status=status, reverse=reverse, standstill=standstill,
            gnss_trusted=trusted, last_fix=int(g.fix) if g is not None else 0,
            last_height_m=g.height_m if g is not None else math.nan,
            last_num_sv=g.num_sv if g is not None else math.nan, last_hdop=g.hdop if g is not None else math.nan,
            gnss_state=self._gnss_state, can_state=self._can_state, dropped=sum(self._drops.values()),
            corr_age_s=c.age_s() if c is not None else math.nan,
            corr_state=c.state if c is not None else SourceState.NOT_CONFIGURED,
            corr_stale=(c is not None and not c.age_s() <= self.cfg.corrections_max_age_s),
            geoid_sep_m=self.gnss_source.geoid_sep_m if self.gnss_source is not None else math.nan,
            faults=trust.faults, trusted=trust.trusted, fault_bits=trust.bits, host_clock=HOST_CLOCK_CODES[trust.host_clock],
        )

    def _publish(self, o: OutputFix, nmea: bool = True) -> None:
        self._last_out_wall = self.clock.monotonic()
        if self.can_out is not None:
            self.can_out.send(o)
        if self.nmea is not None and nmea and math.isfinite(o.lat_deg) and o.mode != Mode.INIT:
            # nothing before the first fused (or gnss-only) position: sentences without a fix make gpsd learn a
            # wrong NMEA cycle (it then reports two TPVs per step for the whole session, one of them without a fix)
            self.nmea.broadcast(nmea_sentences(o, types=self.nmea.types))
        if self.corrections is not None and math.isfinite(o.lat_deg) and o.mode != Mode.INIT:
            self.corrections.position(o)  # GGA for a VRS caster (sent every gga_every_s)
        for sink in self.extra_outputs:
            sink.publish(o)

    def _heartbeat(self, now: float) -> None:
        """No step for heartbeat_s: publish the last fix (gnss-only) or no position, with the source states."""
        self._health()  # states as of now: the heartbeat is there to carry them
        g = self._last_fix
        if g is not None and now - self._last_fix_wall <= self.cfg.gnss_only_max_age_s:
            heading = math.degrees(g.course_rad) % 360.0 if math.isfinite(g.course_rad) else math.nan
            trust = self._trust("", self._state.status, g.speed_mps, g.h_std_m)
            o = self._output_fix(g.t_s, g.lat_deg, g.lon_deg, heading, g.speed_mps, trust.h_std_m, math.nan, MODE_GNSS_ONLY,
                                 self._state.status, False, False, False, trust)
        else:
            t = self._state.t_s if math.isfinite(self._state.t_s) else time.time()  # nothing yet: the host's UTC
            trust = self._trust("", self._state.status, math.nan, math.nan)
            o = self._output_fix(t, math.nan, math.nan, math.nan, math.nan, math.nan, math.nan, Mode.INIT,
                                 self._state.status, False, False, False, trust)
        self._publish(o)
        self.heartbeats += 1
        if self.on_heartbeat is not None:
            self.on_heartbeat(o)

    def _health(self) -> None:
        g = self._snap_gnss()
        c = self._snap_can()
        faults = []
        for name, st in (("gnss", g), ("can", c)):
            if st.state in UNHEALTHY:
                faults.append(f"{name}-{st.state.value}")
        faults += _output_faults(self.can_out, self.corrections, self.cfg.corrections_max_age_s)
        if self.host_clock.verdict.state == HostClockState.OFF:
            faults.append(HOST_CLOCK_OFF)
        with self._lock:
            self._gnss_state, self._can_state = g.state, c.state
            self._faults = tuple(faults)
            self._engine_rej = dict(self.engine.rejections)  # copied here: only this thread mutates it
        with self._progress:
            self._progress.notify_all()

    # ------------------------------------------------------------------ status
    def _snap_gnss(self) -> SourceStatus:
        src = self.gnss_source or _NotConfigured("gnss")
        return src.snapshot(self.cfg.silence_timeout_s)

    def _snap_can(self) -> SourceStatus:
        src = self.can_source or _NotConfigured("can")
        st = src.snapshot(self.cfg.silence_timeout_s, self.cfg.flood_fps)
        if self.decode_report.rejected:
            rej = dict(st.rejected)
            for k, v in self.decode_report.rejected.items():
                rej[k] = rej.get(k, 0) + v
            st = SourceStatus(**{**st.__dict__, "rejected": rej})
        return st

    def _notes(self) -> list[str]:
        hc = self.host_clock.verdict
        clock = []
        if hc.state == HostClockState.CORRECTED:  # gnss.csv holds the moved times: say by how much
            clock = [f"host clock {hc.lag_s:+.3f} s off the receiver's UTC: the fix times in gnss.csv are moved onto "
                     f"the bus clock by {hc.correction_s:+.3f} s"]
        elif hc.state == HostClockState.OFF:
            clock = [f"host clock {hc.lag_s:+.3f} s off the receiver's UTC, not corrected (outputs untrusted)"]
        with self._lock:
            return clock + [f"{k}: {v}" for k, v in sorted(self._events.items())] + [f"dropped, {k}: {v}" for k, v in sorted(self._drops.items())]

    def status(self) -> LiveStatus:
        g, c = self._snap_gnss(), self._snap_can()
        faults = []
        for name, st in (("gnss", g), ("can", c)):
            if st.state in UNHEALTHY:
                faults.append(f"{name}-{st.state.value}")
        faults += _output_faults(self.can_out, self.corrections, self.cfg.corrections_max_age_s)
        hc = self.host_clock.verdict
        if hc.state == HostClockState.OFF:
            faults.append(HOST_CLOCK_OFF)
        with self._lock:
            lat = sorted(self._latency_s)
        p50 = lat[len(lat) // 2] * 1e3 if lat else math.nan
        p99 = lat[min(len(lat) - 1, int(0.99 * len(lat)))] * 1e3 if lat else math.nan
        with self._lock:
            drops = dict(self._drops)
            events = dict(self._events)
            error = self._error
            engine_rej = dict(self._engine_rej)
        st = self._state
        return LiveStatus(
            running=self.running, gnss=g, can=c, steps=self.steps, outputs=self.outputs, mode=st.mode,
            fusion_status=st.status, last_t_s=st.t_s, queue_len=len(self.queue), drops=drops,
            faults=tuple(faults), events=events, engine_rejections=engine_rej,
            nmea_clients=self.nmea.n_clients if self.nmea is not None else 0,
            latency_p50_ms=p50, latency_p99_ms=p99, error=error, heartbeats=self.heartbeats, late_fixes=self.late_fixes,
            corrections=self.corrections.snapshot() if self.corrections is not None else CorrectionStatus(),
            output_errors=_output_errors(self.can_out, self.extra_outputs),
            engine_faults=self._engine_faults, host_clock=hc.state.value, host_clock_lag_s=hc.lag_s,
            host_clock_correction_s=hc.correction_s, outputs_capped=self.outputs_capped,
            untrusted_outputs=self.untrusted_outputs,
            duplicates=self.can_source.duplicates if self.can_source is not None else 0,
        )

    def wait_until(self, predicate: Callable[["LiveLoop"], bool], timeout_s: float) -> bool:
        """Block until ``predicate(loop)`` holds (re-checked after every processed item and health check)."""
        deadline = time.monotonic() + timeout_s
        with self._progress:
            while not predicate(self):
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._progress.wait(min(left, HEALTH_PERIOD_S))
        return True
