"""Typed status of a live session: per-source state and counters, the fusion state, every drop counted.

A :class:`LiveStatus` is an immutable snapshot (``LiveLoop.status()``); the
loop keeps the mutable counters to itself and copies them out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum


class SourceState(str, Enum):
    """What a source is doing now (the CAN/NMEA status encodings use these names)."""

    CONNECTED = "connected"  # open and delivering
    RECONNECTING = "reconnecting"  # lost (unplugged, dropped, not there yet): retrying with backoff
    SILENT = "silent"  # open, but nothing received for longer than the silence timeout
    ENDED = "ended"  # a file source reached its end
    NOT_CONFIGURED = "not-configured"
    FLOOD = "flood"  # CAN: frame rate above the flood threshold (frames are still read)
    DEGRADED = "degraded"  # bytes arrive but are garbage (bad checksums, junk) or give no fix


STATE_CODES = {  # RTKDR_STATUS.GNSS_STATE / CAN_STATE (rtkdr_output.dbc VAL_ tables)
    SourceState.CONNECTED: 0,
    SourceState.RECONNECTING: 1,
    SourceState.SILENT: 2,
    SourceState.ENDED: 3,
    SourceState.NOT_CONFIGURED: 4,
    SourceState.FLOOD: 5,
    SourceState.DEGRADED: 6,
}
UNHEALTHY = (SourceState.RECONNECTING, SourceState.SILENT, SourceState.FLOOD, SourceState.DEGRADED)


@dataclass(frozen=True)
class SourceStatus:
    """One input source.

    ``connects``: successful opens (1 = never lost). ``disconnects``: losses seen.
    ``received``: bytes (GNSS) or frames (CAN) read. ``items``: fixes / mapped
    frames handed to the loop. ``ignored``: CAN frames of ids the [can] map does
    not use (never queued). ``age_s``: clock time since the last byte/frame
    (inf if none yet). ``frame_rate_hz``: CAN frames per second over the last window.
    ``rejected``: reasons the source refused input (parse errors, checksums...).
    """

    name: str
    url: str
    state: SourceState
    connects: int = 0
    disconnects: int = 0
    received: int = 0
    items: int = 0
    ignored: int = 0
    age_s: float = math.inf
    frame_rate_hz: float = 0.0
    last_error: str = ""
    rejected: dict[str, int] = field(default_factory=dict)

    @property
    def n_rejected(self) -> int:
        return sum(self.rejected.values())

    def brief(self, what: str) -> str:
        """``gnss connected 120 fixes, 3 rejected (bad checksum 3), last error: ...`` for the status line."""
        text = f"{self.name} {self.state.value} {self.items} {what}"
        if self.rejected:
            top = sorted(self.rejected.items(), key=lambda kv: -kv[1])[:2]
            text += f", {self.n_rejected} rejected (" + "; ".join(f"{k} {v}" for k, v in top) + ")"
        if self.last_error and self.state != SourceState.CONNECTED:
            text += f", last error: {self.last_error[:80]}"
        return text


@dataclass(frozen=True)
class CorrectionStatus:
    """The NTRIP corrections (``--ntrip``): state, bytes/messages forwarded to the receiver, age.

    ``age_s``: host-clock time since the last RTCM message was written to the
    receiver (inf before the first). ``messages``: RTCM3 message counts by type
    (checked with pyrtcm). ``gga_sent``: GGA sentences uploaded (VRS).
    """

    state: SourceState = SourceState.NOT_CONFIGURED
    url: str = ""
    connects: int = 0
    disconnects: int = 0
    bytes_forwarded: int = 0
    messages: dict[int, int] = field(default_factory=dict)
    rejected: dict[str, int] = field(default_factory=dict)
    gga_sent: int = 0
    age_s: float = math.inf
    last_error: str = ""
    mount: str = ""  # the mount point asked for (rtkdr.live.ntrip)

    def brief(self) -> str:
        if self.state == SourceState.NOT_CONFIGURED:
            return "rtcm not-configured"
        age = f"age {self.age_s:.1f} s" if math.isfinite(self.age_s) else "no corrections yet"
        text = f"rtcm {self.state.value}{'' if self.state == SourceState.CONNECTED else ' (lost)'} {sum(self.messages.values())} msgs {age}"
        text += f" from {self.mount}" if self.mount else ""
        if self.rejected:
            text += f", {sum(self.rejected.values())} rejected"
        if self.last_error and self.state != SourceState.CONNECTED:
            text += f", last error: {self.last_error[:80]}"
        return text


@dataclass(frozen=True)
class LiveStatus:
    """A snapshot of the session.

    ``faults``: short tags of what is wrong now, e.g. ``("can-silent",)``,
    ``("gnss-reconnecting",)``, ``("can-flood",)``; empty when all is well.
    ``drops``: every input the loop did not use, by reason (queue overflow,
    late samples, the engine's own rejections prefixed ``engine: ``).
    ``events``: noteworthy but not dropped (e.g. a GNSS fix processed after a
    later speed step). ``engine_rejections``: :attr:`rtkdr.core.Engine.rejections`
    (samples the estimator ignored, fixes it did not apply, by reason).
    ``latency_p99_ms``: input receipt -> output written, over the recent steps.
    """

    running: bool
    gnss: SourceStatus
    can: SourceStatus
    steps: int
    outputs: int
    mode: str
    fusion_status: str
    last_t_s: float
    queue_len: int
    drops: dict[str, int]
    faults: tuple[str, ...]
    events: dict[str, int] = field(default_factory=dict)
    engine_rejections: dict[str, int] = field(default_factory=dict)
    nmea_clients: int = 0
    latency_p50_ms: float = math.nan
    latency_p99_ms: float = math.nan
    error: str = ""
    heartbeats: int = 0
    late_fixes: int = 0
    corrections: CorrectionStatus = field(default_factory=CorrectionStatus)
    output_errors: dict[str, str] = field(default_factory=dict)  # output name -> why it is not sending now
    engine_faults: tuple[str, ...] = ()  # the engine's flags on the last step (StepOutput.faults; docs/faults.md)
    host_clock: str = "unknown"  # unknown | ok | corrected | off (rtkdr.live.clock.HostClockCheck)
    host_clock_lag_s: float = math.nan  # bus time at a fix's arrival minus the fix's time, median, uncorrected [s]
    host_clock_correction_s: float = 0.0  # added to every fix time [s]
    outputs_capped: int = 0  # steps not published for the output rate cap (in the record all the same)
    untrusted_outputs: int = 0  # outputs marked untrusted (rtkdr.live.trust)
    duplicates: int = 0  # CAN frames dropped as duplicates (same id and data within the window)

    @property
    def n_dropped(self) -> int:
        return sum(self.drops.values())

    def summary(self) -> str:
        """One line for a terminal."""
        faults = ",".join(self.faults + tuple(f"engine:{f}" for f in self.engine_faults)) or "ok"
        parts = [f"steps {self.steps} mode {self.mode} ({self.fusion_status})", self.gnss.brief("fixes"),
                 self.can.brief("frames") + f" {self.can.frame_rate_hz:.0f} fps"]
        if self.corrections.state != SourceState.NOT_CONFIGURED:
            parts.append(self.corrections.brief())
        if self.heartbeats:
            parts.append(f"gnss-only/heartbeat outputs {self.heartbeats}")
        if self.host_clock in ("corrected", "off"):
            what = f"corrected by {self.host_clock_correction_s:+.3f} s" if self.host_clock == "corrected" else "not corrected: untrusted"
            parts.append(f"host clock {self.host_clock_lag_s:+.3f} s off the receiver's UTC, {what}")
        if self.duplicates:
            parts.append(f"duplicate CAN frames dropped {self.duplicates}")
        if self.outputs_capped:
            parts.append(f"outputs capped {self.outputs_capped}")
        parts += [f"dropped {self.n_dropped}", f"p99 {self.latency_p99_ms:.2f} ms", faults]
        return " | ".join(parts)
