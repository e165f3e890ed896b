"""CAN logs -> wheel speeds / ticks, yaw rate, IMU and reverse state, through a DBC and the [can] map.

Formats: candump ``-L`` logs (``(unix_time) can0 1AB#DEADBEEF``) with our own
line parser (python-can's reader is ~5x slower and a car log is ~2000
frames/s, almost all unmapped); Vector ASC/BLF and PEAK TRC through
python-can's readers. Frames are filtered by the mapped frame ids (and bus)
*before* anything is decoded; only mapped frames go to cantools.

Emission: WheelSpeeds when all four wheel signals have been updated (every
frame when one message carries all four), WheelSpeed per vehicle-speed frame,
WheelTicks like WheelSpeeds, YawRate per yaw frame, Imu when all mapped IMU
axes have been updated (unmapped axes nan). The last gear/reverse state is
applied to every wheel record (False until the first gear frame).

Bus names: candump logs name the bus (``can0``); ASC/BLF/TRC number it. A
mapped ``channel = "canN"`` matches bus name ``canN`` or bus index N, where
the index is 0-based as python-can gives it for ASC/BLF (TRC's 1-based bus
numbers are shifted to 0-based here).

ASC time: python-can adds the "Begin Triggerblock" wall-clock date (1 ms
resolution, read in the local time zone) to the relative stamps, so absolute
ASC times are only good to 1 ms; BLF and TRC keep microseconds.
"""

from __future__ import annotations

import binascii
import io
import math
import struct
import zlib
from collections import Counter
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import can
import cantools

from rtkdr.core.types import Imu, WheelSpeed, WheelSpeeds, WheelTicks, YawRate
from rtkdr.io.errors import DriveFormatError, ReadReport
from rtkdr.io.readers.canmap import (
    IMU_KEYS,
    WHEEL_SPEED_KEYS,
    WHEEL_TICK_KEYS,
    CanMap,
    CanSignal,
    resolve_unit,
)
from rtkdr.io.readers.context import ReaderContext

MAX_STANDARD_ID = 0x7FF
MAX_EXTENDED_ID = 0x1FFFFFFF
STANDARD_ID_HEX_DIGITS = 3
"""candump writes 3 hex digits for 11-bit ids and 8 for 29-bit ids."""

Record = WheelSpeed | WheelSpeeds | WheelTicks | YawRate | Imu
_IMU_FIELDS = {
    "acc_x": "acc_x_mps2", "acc_y": "acc_y_mps2", "acc_z": "acc_z_mps2",
    "gyro_x": "gyro_x_rps", "gyro_y": "gyro_y_rps", "gyro_z": "gyro_z_rps",
}


_DECODE_ERRORS = (cantools.database.DecodeError, cantools.database.Error, ValueError, KeyError, struct.error)


def _load_dbc(path: Path) -> Any:
    if not path.is_file():
        raise DriveFormatError(path, "DBC file not found (drive.toml [can] dbc)")
    try:
        # strict=False: real DBCs (opendbc's) have overlapping signals cantools' strict mode rejects.
        return cantools.database.load_file(str(path), strict=False)
    except (cantools.database.UnsupportedDatabaseFormatError, cantools.database.Error, UnicodeDecodeError, OSError) as exc:
        raise DriveFormatError(path, f"cannot load DBC: {str(exc)[:200]}") from exc


def _channel_index(channel: str) -> int | None:
    digits = ""
    for ch in reversed(channel):
        if not ch.isdigit():
            break
        digits = ch + digits
    return int(digits) if digits else None


@dataclass
class _Plan:
    """What to take from one DBC message: which signals feed which inputs."""

    message: Any
    channel: str | None
    channel_index: int | None
    targets: list[tuple[CanSignal, float]]  # (signal map, sign * unit factor)
    decode_choices: bool

    def channel_ok(self, ch: object) -> bool:
        if self.channel is None:
            return True
        if isinstance(ch, str):
            return ch == self.channel or (ch.isdigit() and int(ch) == self.channel_index)
        if isinstance(ch, int):
            return ch == self.channel_index
        return False


@dataclass
class _Group:
    keys: tuple[str, ...]
    values: dict[str, float] = field(default_factory=dict)
    updated: set[str] = field(default_factory=set)

    def update(self, key: str, v: float) -> None:
        self.values[key] = v
        self.updated.add(key)

    def complete(self) -> bool:
        if len(self.updated) == len(self.keys):
            self.updated.clear()
            return True
        return False


class CanDecoder:
    """Decodes mapped frames to records; one per log (it holds the reverse state)."""

    def __init__(self, can_map: CanMap, report: ReadReport):
        self.report = report
        self.map = can_map
        db = _load_dbc(can_map.dbc_path)
        missing: list[str] = []
        plans: dict[tuple[int, bool, str | None], _Plan] = {}
        for sig in can_map.signals:
            try:
                msg = db.get_message_by_name(sig.message)
            except KeyError:
                missing.append(f"message {sig.message!r} (for {sig.key})")
                continue
            try:
                dbc_sig = msg.get_signal_by_name(sig.signal)
            except KeyError:
                missing.append(f"signal {sig.message}.{sig.signal} (for {sig.key})")
                continue
            factor = 1.0 if sig.key in ("gear", "reverse") else resolve_unit(sig, dbc_sig.unit, can_map.source)
            k = (msg.frame_id, bool(msg.is_extended_frame), sig.channel)
            plan = plans.get(k)
            if plan is None:
                plan = plans[k] = _Plan(msg, sig.channel, None if sig.channel is None else _channel_index(sig.channel), [], False)
            plan.targets.append((sig, sig.sign * factor))
            if sig.key == "gear" and isinstance(sig.reverse_value, str):
                plan.decode_choices = True
        if missing:
            raise DriveFormatError(
                can_map.dbc_path,
                "the DBC lacks what drive.toml [can] maps: " + "; ".join(missing),
            )
        self.plans: dict[int, list[_Plan]] = {}
        for (fid, _ext, _ch), plan in plans.items():
            self.plans.setdefault(fid, []).append(plan)
        self.ids = frozenset(self.plans)
        keys = set(can_map.keys)
        self.wheels = _Group(WHEEL_SPEED_KEYS) if keys & set(WHEEL_SPEED_KEYS) else None
        self.ticks = _Group(WHEEL_TICK_KEYS) if keys & set(WHEEL_TICK_KEYS) else None
        imu_keys = tuple(k for k in IMU_KEYS if k in keys)
        self.imu = _Group(imu_keys) if imu_keys else None
        self.reverse = False
        self._decoded: Counter[str] = Counter()  # message name -> frames decoded
        self._off_channel: Counter[tuple[str, str]] = Counter()  # (message, bus seen) -> frames skipped for the channel

    def finish(self) -> None:
        """After the log: a mapped message never decoded because every frame of it was on another bus is said,
        with the buses it was on (a wrong ``channel`` in drive.toml, else silent: no records, no rejections)."""
        for plan in (p for plans in self.plans.values() for p in plans):
            name = plan.message.name
            seen = sorted({bus for (msg, bus), n in self._off_channel.items() if msg == name})
            if not self._decoded[name] and seen:
                n = sum(n for (msg, _), n in self._off_channel.items() if msg == name)
                self.report.note(f"{name}: no frame on channel {plan.channel!r} (drive.toml [can]); {n} on {', '.join(seen)}")

    def decode(self, t_s: float, frame_id: int, is_extended: bool, channel: object, data: bytes,
               where: str) -> list[Record]:
        """Records from one frame (already known to have a mapped id)."""
        out: list[Record] = []
        for plan in self.plans[frame_id]:
            if bool(plan.message.is_extended_frame) != is_extended:
                continue
            if not plan.channel_ok(channel):
                self._off_channel[(plan.message.name, str(channel))] += 1
                continue
            self._decoded[plan.message.name] += 1
            try:
                values = plan.message.decode(data, decode_choices=plan.decode_choices)
            except _DECODE_ERRORS as exc:
                self.report.reject(f"{plan.message.name}: frame does not decode", f"{where}: {str(exc)[:60]}")
                continue
            self._apply(plan, values, t_s, where, out)
        return out

    def _apply(self, plan: _Plan, values: dict[str, Any], t_s: float, where: str, out: list[Record]) -> None:
        touched_w = touched_t = touched_i = False
        for sig, factor in plan.targets:
            raw = values.get(sig.signal)
            key = sig.key
            if key == "gear":
                self.reverse = _is_reverse(raw, sig.reverse_value)
                continue
            if key == "reverse":
                self.reverse = bool(_number(raw))
                continue
            v = _number(raw)
            if not math.isfinite(v):
                self.report.reject(f"{sig.message}.{sig.signal}: non-finite value", where)
                continue
            v *= factor
            if key in WHEEL_SPEED_KEYS:
                assert self.wheels is not None
                self.wheels.update(key, v)
                touched_w = True
            elif key in WHEEL_TICK_KEYS:
                assert self.ticks is not None
                self.ticks.update(key, v)
                touched_t = True
            elif key in _IMU_FIELDS:
                assert self.imu is not None
                self.imu.update(key, v)
                touched_i = True
            elif key == "vehicle_speed":
                out.append(WheelSpeed(t_s, v, self.reverse))
                self.report.accept("wheels")
            elif key == "yaw_rate":
                out.append(YawRate(t_s, v))
                self.report.accept("yaw_rate")
        if touched_w and self.wheels is not None and self.wheels.complete():
            w = self.wheels.values
            out.append(WheelSpeeds(t_s, w["wheel_speed_fl"], w["wheel_speed_fr"], w["wheel_speed_rl"], w["wheel_speed_rr"], self.reverse))
            self.report.accept("wheels")
        if touched_t and self.ticks is not None and self.ticks.complete():
            w = self.ticks.values
            out.append(WheelTicks(t_s, w["wheel_ticks_fl"], w["wheel_ticks_fr"], w["wheel_ticks_rl"], w["wheel_ticks_rr"], self.reverse))
            self.report.accept("wheels")
        if touched_i and self.imu is not None and self.imu.complete():
            kw = {_IMU_FIELDS[k]: v for k, v in self.imu.values.items()}
            out.append(Imu(t_s, **kw))
            self.report.accept("imu")


def _number(raw: Any) -> float:
    if raw is None:
        return math.nan
    if hasattr(raw, "value") and hasattr(raw, "name"):  # cantools NamedSignalValue
        raw = raw.value
    try:
        return float(raw)
    except (TypeError, ValueError):
        return math.nan


def _is_reverse(raw: Any, reverse_value: str | float | None) -> bool:
    if isinstance(reverse_value, str):
        name = raw.name if hasattr(raw, "name") else str(raw)
        return name == reverse_value
    return _number(raw) == reverse_value


def _decoder(context: ReaderContext, name: str, report: ReadReport) -> CanDecoder:
    if context.can_map is None:
        raise DriveFormatError(name, "a CAN log needs the drive.toml [can] map (ReaderContext.can_map)")
    return CanDecoder(context.can_map, report)


# -- candump -L --------------------------------------------------------------

def read_candump(stream: IO[bytes], *, name: str, report: ReadReport, context: ReaderContext) -> Iterator[Record]:
    """Yield records from a candump ``-L`` log (``(t) bus ID#DATA``, also ``ID##F DATA`` CAN FD, ``ID#R``)."""
    dec = _decoder(context, name, report)
    ids = dec.ids
    n_frames = 0
    try:
        for line_no, line in enumerate(stream, start=1):
            parts = line.split()
            if len(parts) < 3:
                if parts:
                    report.reject("malformed candump line", f"line {line_no}")
                continue
            frame = parts[2]
            h = frame.find(b"#")
            if h <= 0 or not parts[0].startswith(b"(") or not parts[0].endswith(b")"):
                report.reject("malformed candump line", f"line {line_no}")
                continue
            try:
                fid = int(frame[:h], 16)
            except ValueError:
                report.reject("malformed candump frame id", f"line {line_no}")
                continue
            n_frames += 1
            if fid not in ids:
                continue  # unmapped traffic: counted in "can frames", never decoded
            ext = h > STANDARD_ID_HEX_DIGITS
            if fid > (MAX_EXTENDED_ID if ext else MAX_STANDARD_ID):
                report.reject("frame id out of range", f"line {line_no}")
                continue
            payload = frame[h + 1 :]
            if payload.startswith(b"#"):  # CAN FD: ID##<flags><data>
                payload = payload[2:]
            elif payload[:1] in (b"R", b"r"):
                report.reject("remote frame (no data)", f"line {line_no}")
                continue
            try:
                t = float(parts[0][1:-1])
                data = binascii.unhexlify(payload)
            except (ValueError, binascii.Error):
                report.reject("malformed candump time or payload", f"line {line_no}")
                continue
            if not math.isfinite(t):
                report.reject("non-finite time stamp", f"line {line_no}")
                continue
            yield from dec.decode(t, fid, ext, parts[1].decode("ascii", "replace"), data, f"line {line_no}")
    finally:
        report.accept("can frames", n_frames)
        dec.finish()


# -- python-can formats ----------------------------------------------------------

_PYCAN_ERRORS: tuple[type[BaseException], ...] = (
    ValueError, struct.error, zlib.error, EOFError, IndexError, KeyError, UnicodeDecodeError, OverflowError,
)


def _read_pycan(messages: Iterable[Any], name: str, report: ReadReport, context: ReaderContext,
                channel_offset: int = 0) -> Iterator[Record]:
    dec = _decoder(context, name, report)
    ids = dec.ids
    it = iter(messages)
    n = 0
    try:
        while True:
            try:
                msg = next(it)
            except StopIteration:
                break
            except _PYCAN_ERRORS as exc:
                if n == 0:
                    raise DriveFormatError(name, f"python-can cannot read this file: {str(exc)[:120]}") from exc
                report.reject("corrupt rest of file (python-can stopped)", f"after frame {n}: {str(exc)[:60]}")
                break
            n += 1
            where = f"frame {n}"
            if msg.is_error_frame:
                report.reject("error frame", where)
                continue
            if msg.arbitration_id not in ids:
                continue
            if msg.is_remote_frame:
                report.reject("remote frame (no data)", where)
                continue
            ch = msg.channel
            if isinstance(ch, int):
                ch -= channel_offset
            if not math.isfinite(msg.timestamp):
                report.reject("non-finite time stamp", where)
                continue
            yield from dec.decode(float(msg.timestamp), msg.arbitration_id, bool(msg.is_extended_id), ch,
                                  bytes(msg.data), where)
    finally:
        report.accept("can frames", n)
        dec.finish()


def read_asc(stream: IO[bytes], *, name: str, report: ReadReport, context: ReaderContext) -> Iterator[Record]:
    """Vector ASC with absolute times (Begin Triggerblock date + offsets; 1 ms resolution)."""
    text = io.TextIOWrapper(stream, encoding="latin-1", newline=None)
    try:
        yield from _read_pycan(can.ASCReader(text, relative_timestamp=False), name, report, context)
    finally:
        # python-can closes the file it read to the end; otherwise hand the binary stream back.
        if not text.closed:
            text.detach()


def read_blf(stream: IO[bytes], *, name: str, report: ReadReport, context: ReaderContext) -> Iterator[Record]:
    """Vector BLF (absolute times from the file's start time)."""
    try:
        reader = can.BLFReader(stream)
    except (can.io.blf.BLFParseError, *_PYCAN_ERRORS) as exc:
        raise DriveFormatError(name, f"not a readable BLF file: {str(exc)[:120]}") from exc
    yield from _read_pycan(reader, name, report, context)


def read_trc(stream: IO[bytes], *, name: str, report: ReadReport, context: ReaderContext) -> Iterator[Record]:
    """PEAK TRC (absolute times from $STARTTIME; bus numbers 1-based -> 0-based)."""
    text = io.TextIOWrapper(stream, encoding="latin-1", newline=None)
    try:
        yield from _read_pycan(can.TRCReader(text), name, report, context, channel_offset=1)
    finally:
        # python-can closes the file it read to the end; otherwise hand the binary stream back.
        if not text.closed:
            text.detach()
