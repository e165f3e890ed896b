"""Replaying a recorded drive *into* a live session, in time order (tests, benchmark, bench rigs).

The live loop processes items in arrival order; for it to reproduce
``run_drive`` exactly, inputs must reach its queue in ``run_drive``'s merge
order. :class:`LockstepFeeder` guarantees that across threads: before it
writes a GNSS epoch (to a pty / TCP socket) it waits until the loop has
queued every CAN frame sent so far, and before it sends the next CAN frame it
waits until that epoch's fix is queued. Between GNSS epochs, CAN frames go out
back to back (one bus keeps its order). The feeder thus plays the role of a
controlled clock: time advances only as fast as the loop takes it in, which
is much faster than real time.

``fix_sentences`` turns a GnssFix into the GGA + RMC + GST a receiver would
send (8 decimals of minutes, time to 1 ms); ``candump_frames`` reads the raw
frames of a candump log.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

from rtkdr.core.types import GnssFix
from rtkdr.core.units import MPS_TO_KNOT, RAD_TO_DEG
from rtkdr.io.readers.can import CanDecoder
from rtkdr.io.readers.canmap import IMU_KEYS
from rtkdr.live.loop import LiveLoop
from rtkdr.live.outputs import _hhmmss, _sentence



@dataclass(frozen=True)
class RawFrame:
    t_s: float
    channel: str
    frame_id: int
    is_extended: bool
    data: bytes


def candump_frames(path: Path, channel: str | None = None) -> list[RawFrame]:
    """Frames of a candump ``-L`` log (``(t) canN ID#DATA``), optionally of one bus only."""
    out = []
    with open(path, "rb") as f:
        for line in f:
            parts = line.split()
            if len(parts) < 3:
                continue
            bus = parts[1].decode("ascii", "replace")
            if channel is not None and bus != channel:
                continue
            fid, _, payload = parts[2].partition(b"#")
            if payload.startswith(b"#") or payload[:1] in (b"R", b"r"):
                continue  # CAN FD / remote frames: not replayed here
            out.append(RawFrame(float(parts[0][1:-1]), bus, int(fid, 16), len(fid) > 3, bytes.fromhex(payload.decode())))
    return out


def _ddmm(v: float, width: int, pos: str, neg: str) -> str:
    a = abs(v)
    deg = int(a)
    minutes = (a - deg) * 60.0
    return f"{deg:0{width}d}{minutes:011.8f},{pos if v >= 0 else neg}"


def fix_sentences(g: GnssFix, talker: str = "GN") -> bytes:
    """GGA + RMC + GST of one receiver fix (what a receiver would send for ``g``)."""
    hms, dmy = _hhmmss(g.t_s)
    pos = f"{_ddmm(g.lat_deg, 2, 'N', 'S')},{_ddmm(g.lon_deg, 3, 'E', 'W')}"
    f = lambda v, fmt: format(v, fmt) if math.isfinite(v) else ""  # noqa: E731
    sv = f"{int(g.num_sv):02d}" if math.isfinite(g.num_sv) else ""
    gga = f"{talker}GGA,{hms},{pos},{int(g.fix)},{sv},{f(g.hdop, '.2f')},{f(g.height_m, '.3f')},M,0.000,M,,"
    mode = {1: "A", 2: "D", 4: "R", 5: "F", 6: "E"}.get(int(g.fix), "A")
    rmc = f"{talker}RMC,{hms},A,{pos},{f(g.speed_mps * MPS_TO_KNOT, '.4f')},{f(g.course_rad * RAD_TO_DEG, '.3f')},{dmy},,,{mode},V"
    sn, se = g.std_north_m, g.std_east_m
    if not (math.isfinite(sn) and math.isfinite(se)) and math.isfinite(g.h_std_m):
        sn = se = g.h_std_m / math.sqrt(2.0)
    gst = f"{talker}GST,{hms},,,,,{f(sn, '.4f')},{f(se, '.4f')},"
    return _sentence(gga) + _sentence(rmc) + _sentence(gst)


RANK_YAW, RANK_IMU, RANK_WHEELS, RANK_GNSS = 0, 1, 2, 3  # run_drive's merge order on equal times


def frame_ranks(decoder: CanDecoder) -> dict[int, int]:
    """Frame id -> merge rank of what it carries (yaw rate first, then IMU, then wheels), as run_drive merges."""
    ranks = {}
    for fid, plans in decoder.plans.items():
        keys = {sig.key for plan in plans for sig, _ in plan.targets}
        ranks[fid] = RANK_YAW if "yaw_rate" in keys else RANK_IMU if keys & set(IMU_KEYS) else RANK_WHEELS
    return ranks


def time_ordered(fixes: Iterable[GnssFix], frames: Iterable[RawFrame],
                 ranks: dict[int, int] | None = None) -> Iterator[tuple[str, float, object]]:
    """("frame" | "gnss", t_s, item) in run_drive's order: by time, and on equal times yaw rate, IMU, wheels, GNSS.

    ``ranks`` (see :func:`frame_ranks`) orders CAN frames with the same time
    stamp (a log may hold a wheel frame and a yaw frame stamped the same
    microsecond, in either order); without it frames keep the log's order.
    """
    r = ranks or {}
    a = sorted((("frame", f.t_s, r.get(f.frame_id, RANK_WHEELS), i, f) for i, f in enumerate(frames)), key=lambda x: (x[1], x[2], x[3]))
    b = (("gnss", g.t_s, RANK_GNSS, i, g) for i, g in enumerate(fixes))
    for kind, t, _rank, _i, item in heapq.merge(a, b, key=lambda x: (x[1], x[2])):
        yield kind, t, item


class FeedTimeout(RuntimeError):
    """The loop did not take an input in time (it is stuck or a source is down)."""


class LockstepFeeder:
    """Feeds a time-ordered stream into a running :class:`LiveLoop` (see the module docstring)."""

    def __init__(self, loop: LiveLoop, write_gnss: Callable[[bytes], None], send_frame: Callable[[RawFrame], None],
                 timeout_s: float = 10.0):
        self.loop = loop
        self.write_gnss = write_gnss
        self.send_frame = send_frame
        self.timeout_s = timeout_s
        self.frames_sent = 0
        self.fixes_sent = 0

    def _frames_in(self, loop: LiveLoop) -> int:
        src = loop.can_source
        assert src is not None
        return src.c.items + src.c.ignored + src.duplicates

    def _fixes_in(self, loop: LiveLoop) -> int:
        src = loop.gnss_source
        assert src is not None
        return src.c.items

    def _wait(self, what: str, pred: Callable[[LiveLoop], bool]) -> None:
        if not self.loop.wait_until(pred, self.timeout_s):
            raise FeedTimeout(f"live loop did not take {what} within {self.timeout_s} s: {self.loop.status().summary()}")

    def feed(self, events: Iterable[tuple[str, float, object]], on_gnss: Callable[[int], None] | None = None) -> None:
        for kind, _t, item in events:
            if kind == "gnss":
                n = self.frames_sent
                # the frames so far queued (order) and processed (the clock ticks only as fast as the loop
                # takes it: no backlog builds up, so nothing is dropped for a full queue)
                self._wait(f"{n} CAN frames", lambda lp: self._frames_in(lp) >= n and len(lp.queue) == 0 and not lp.busy)
                self.write_gnss(fix_sentences(item))  # type: ignore[arg-type]
                self.fixes_sent += 1
                k = self.fixes_sent
                self._wait(f"GNSS fix {k}", lambda lp: self._fixes_in(lp) >= k)
                if on_gnss is not None:
                    on_gnss(k)
            else:
                self.send_frame(item)  # type: ignore[arg-type]
                self.frames_sent += 1
        self.drain()

    def drain(self) -> None:
        """Wait until the loop has queued and processed everything sent."""
        n = self.frames_sent
        self._wait("the last CAN frames", lambda lp: self._frames_in(lp) >= n and len(lp.queue) == 0)
        # the item just popped may still be in process: one more round trip through the queue
        self._wait("the queue to drain", lambda lp: len(lp.queue) == 0 and not lp.busy)
