"""RTK corrections for ``rtkdr live``: an NTRIP client whose RTCM3 goes to the receiver's port.

``--ntrip ntrip://user:pass@caster:2101/MOUNT`` (query options: ``gga=S``
seconds between GGA uploads, 0 = never, default ``LiveConfig.gga_every_s``;
``version=1|2``, default 2). The client thread:

* connects to the caster (TCP), sends the NTRIP request (v2: ``GET /MOUNT
  HTTP/1.1`` + ``Ntrip-Version: Ntrip/2.0``; v1: ``GET /MOUNT HTTP/1.0``)
  with HTTP Basic authentication, and accepts ``ICY 200 OK`` (v1) or
  ``HTTP/1.x 200`` (v2, chunked transfer decoded). Any other answer (401,
  404, a source table for an unknown mount point) is an error said in the
  status, and retried;
* frames the stream into RTCM3 messages with the shared push framer
  (:mod:`rtkdr.io.readers.framing`: ``D3``, 10-bit length, CRC-24Q; the
  message number is read with pyrtcm), counts them by type, and writes each whole, valid message to the
  receiver through the GNSS source (serial or TCP; nothing else is written
  to the receiver, and a message is never split by a reconnect). Bytes that
  are not a valid message are counted and skipped (resynchronised on the
  next ``D3``);
* sends the session's position as a GGA every ``gga`` seconds (a VRS caster
  needs it to compute corrections for where the car is). The position is
  the fused one (``LiveLoop`` hands each output to :meth:`NtripClient.position`);
* reconnects with backoff (``reconnect_min_s`` doubling to ``reconnect_max_s``)
  when the caster closes, fails or goes silent for ``silence_s``.

Correction age = loop-clock time since the last message was written to the
receiver: in the status line, ``RTKDR_GNSS.CORR_AGE`` / ``RTKDR_STATUS.CORRECTIONS``
on CAN, and the age-of-differential field of the NMEA GGA output.
"""

from __future__ import annotations

import base64
import math
import socket
import threading
from collections import Counter
from dataclasses import dataclass
from typing import Any, Callable
from urllib.parse import parse_qs, unquote, urlsplit

from rtkdr.io.readers.framing import BadFrame, Framer, RtcmFrame
from rtkdr.live.clock import Clock
from rtkdr.live.status import CorrectionStatus, SourceState

MAX_HEADER_BYTES = 16384  # an HTTP/ICY response header longer than this is not an NTRIP caster
READ_TIMEOUT_S = 0.2
CONNECT_TIMEOUT_S = 5.0
USER_AGENT = "NTRIP rtkdr-live/1"


class NtripUrlError(ValueError):
    """An --ntrip URL rtkdr cannot use (the message says what would work)."""


@dataclass(frozen=True)
class NtripUrl:
    host: str
    port: int
    mount: str
    user: str = ""
    password: str = ""
    gga_every_s: float | None = None  # None: the session's default
    version: int = 2

    def redacted(self) -> str:
        auth = f"{self.user}:***@" if self.user else ""
        return f"ntrip://{auth}{self.host}:{self.port}/{self.mount}"


def parse_ntrip_url(url: str) -> NtripUrl:
    """``ntrip://[user:pass@]host[:port]/MOUNT[?gga=10&version=2]`` (port default 2101)."""
    example = "ntrip://user:pass@caster.example:2101/MOUNT"
    if not url.startswith("ntrip://"):
        raise NtripUrlError(f"--ntrip {url!r}: expected {example}")
    parts = urlsplit(url)
    try:
        port = parts.port or 2101
    except ValueError:
        raise NtripUrlError(f"--ntrip {url!r}: the port must be a number, as in {example}") from None
    mount = parts.path.lstrip("/")
    if not parts.hostname or not mount or "/" in mount:
        raise NtripUrlError(f"--ntrip {url!r}: expected {example} (host and one mount point)")
    opts = {k: v[-1] for k, v in parse_qs(parts.query, keep_blank_values=True).items()}
    unknown = set(opts) - {"gga", "version"}
    if unknown:
        raise NtripUrlError(f"--ntrip {url!r}: unknown option(s) {sorted(unknown)} (known: gga, version)")
    gga = None
    if "gga" in opts:
        try:
            gga = float(opts["gga"])
        except ValueError:
            raise NtripUrlError(f"--ntrip {url!r}: gga must be seconds (0 = never)") from None
        if not (gga >= 0 and math.isfinite(gga)):
            raise NtripUrlError(f"--ntrip {url!r}: gga must be >= 0 seconds")
    version = opts.get("version", "2")
    if version not in ("1", "2"):
        raise NtripUrlError(f"--ntrip {url!r}: version must be 1 or 2")
    return NtripUrl(parts.hostname, port, unquote(mount), unquote(parts.username or ""), unquote(parts.password or ""),
                    gga, int(version))


def request_bytes(u: NtripUrl) -> bytes:
    lines = [f"GET /{u.mount} HTTP/1.1" if u.version == 2 else f"GET /{u.mount} HTTP/1.0",
             f"Host: {u.host}:{u.port}", f"User-Agent: {USER_AGENT}"]
    if u.version == 2:
        lines.append("Ntrip-Version: Ntrip/2.0")
    if u.user:
        token = base64.b64encode(f"{u.user}:{u.password}".encode()).decode("ascii")
        lines.append(f"Authorization: Basic {token}")
    lines.append("Connection: close")
    return ("\r\n".join(lines) + "\r\n\r\n").encode("ascii")


_RTCM_REJECTS = {"rtcm3 header": "bad RTCM3 header (false preamble)", "rtcm3 crc": "bad RTCM3 CRC"}


class RtcmFramer:
    """Bytes in, whole CRC-checked RTCM3 messages out; junk counted in ``rejected`` (the shared push framer)."""

    def __init__(self) -> None:
        self._framer = Framer(kinds=("rtcm3",))
        self.rejected: Counter = Counter()

    def feed(self, data: bytes) -> list[tuple[int, bytes]]:
        """(message number, frame bytes) of every complete valid message; the incomplete tail is kept."""
        out = []
        for frame in self._framer.feed(data):
            if isinstance(frame, RtcmFrame):
                out.append((message_number(frame.raw), frame.raw))
            elif isinstance(frame, BadFrame):
                self.rejected[_RTCM_REJECTS[frame.reason]] += 1
            else:
                self.rejected["bytes outside RTCM3 messages"] += len(frame.data)
        return out


def message_number(frame: bytes) -> int:
    """The RTCM3 message number (DF002) of a framed message, read with pyrtcm (falls back to the 12 bits)."""
    from pyrtcm import RTCMReader

    try:
        msg = RTCMReader.parse(frame)
        return int(msg.identity)
    except Exception:  # noqa: BLE001 - pyrtcm may not know a (proprietary) type: the number is in the first 12 bits
        return (frame[3] << 4) | (frame[4] >> 4)


class NtripClient(threading.Thread):
    """The NTRIP client thread (see the module docstring).

    ``write_receiver(bytes) -> bool`` writes to the receiver (False: not
    connected now; the message is counted as not delivered). ``gga_for(o)``
    gives the GGA sentence of an output (the loop's NMEA formatting).
    """

    def __init__(self, url: str, write_receiver: Callable[[bytes], bool], clock: Clock, gga_every_s: float,
                 gga_for: Callable[[Any], bytes], reconnect_min_s: float = 0.5, reconnect_max_s: float = 30.0,
                 silence_s: float = 10.0):
        super().__init__(name="rtkdr-live-ntrip", daemon=False)
        self.spec = parse_ntrip_url(url)
        self.url = self.spec.redacted()  # never the password in a status line or log
        self.write_receiver = write_receiver
        self.clock = clock
        self.gga_every_s = self.spec.gga_every_s if self.spec.gga_every_s is not None else gga_every_s
        self.gga_for = gga_for
        self.reconnect_min_s, self.reconnect_max_s = reconnect_min_s, reconnect_max_s
        self.silence_s = silence_s
        self.stop_event = threading.Event()
        self._lock = threading.Lock()
        self._state = SourceState.RECONNECTING
        self.connects = 0
        self.disconnects = 0
        self.bytes_forwarded = 0
        self.messages: Counter = Counter()
        self.rejected: Counter = Counter()
        self.gga_sent = 0
        self._last_msg = -math.inf  # loop clock
        self.last_error = ""
        self._position: Any = None

    # ------------------------------------------------------------------ loop side
    def position(self, o: Any) -> None:
        """The latest output (the GGA upload uses it; called by the estimator thread)."""
        self._position = o

    def age_s(self) -> float:
        return self.clock.monotonic() - self._last_msg

    @property
    def state(self) -> SourceState:
        return self._state

    def snapshot(self) -> CorrectionStatus:
        with self._lock:
            rejected = dict(self.rejected)
            for k, v in self._framer_rejected().items():
                rejected[k] = rejected.get(k, 0) + v
            return CorrectionStatus(
                state=self._state, url=self.url, connects=self.connects, disconnects=self.disconnects,
                bytes_forwarded=self.bytes_forwarded, messages=dict(self.messages), rejected=rejected,
                gga_sent=self.gga_sent, age_s=self.age_s(), last_error=self.last_error,
            )

    def _framer_rejected(self) -> Counter:
        f = getattr(self, "_framer", None)
        return f.rejected if f is not None else Counter()

    def stop(self) -> None:
        self.stop_event.set()

    # ------------------------------------------------------------------ thread
    def _lost(self, why: str) -> None:
        with self._lock:
            if self._state == SourceState.CONNECTED:
                self.disconnects += 1
            self._state = SourceState.RECONNECTING
            self.last_error = why[:200]

    def run(self) -> None:
        attempt = 0
        self._framer = RtcmFramer()
        while not self.stop_event.is_set():
            try:
                sock = socket.create_connection((self.spec.host, self.spec.port), timeout=CONNECT_TIMEOUT_S)
            except OSError as exc:
                self._lost(f"cannot connect to {self.spec.host}:{self.spec.port}: {exc}")
            else:
                connects = self.connects
                try:
                    self._session(sock)
                except (OSError, EOFError, ValueError) as exc:
                    self._lost(str(exc))
                finally:
                    sock.close()
                if self.connects > connects:
                    attempt = 0  # it worked for a while: start the backoff again from its minimum
            if self.stop_event.is_set():
                break
            wait = min(self.reconnect_max_s, self.reconnect_min_s * (2.0 ** min(attempt, 30)))
            attempt += 1
            if self.stop_event.wait(wait):
                break

    def _session(self, sock: socket.socket) -> None:
        sock.settimeout(READ_TIMEOUT_S)
        sock.sendall(request_bytes(self.spec))
        body = self._handshake(sock)
        chunked = body[1]
        dechunk = _Dechunker() if chunked else None
        self._framer = RtcmFramer()  # a new stream: half a message from the last one is never joined
        with self._lock:
            self.connects += 1
            self._state = SourceState.CONNECTED
            self.last_error = ""
        last_rx = self.clock.monotonic()
        next_gga = self.clock.monotonic()  # at once: a VRS caster sends nothing before it has a position
        pending = body[0]
        while not self.stop_event.is_set():
            now = self.clock.monotonic()
            if self.gga_every_s > 0 and now >= next_gga and self._position is not None:
                sock.sendall(self.gga_for(self._position))
                with self._lock:
                    self.gga_sent += 1
                next_gga = now + self.gga_every_s
            data = pending
            pending = b""
            if not data:
                try:
                    data = sock.recv(4096)
                except socket.timeout:
                    data = None
                if data == b"":
                    raise EOFError("the caster closed the connection")
            if data is None:
                if self.clock.monotonic() - last_rx > self.silence_s:
                    raise EOFError(f"no corrections for {self.silence_s:.0f} s")
                continue
            last_rx = self.clock.monotonic()
            if dechunk is not None:
                data = dechunk.feed(data)
            self._forward(data)

    def _handshake(self, sock: socket.socket) -> tuple[bytes, bool]:
        """Read the caster's answer; (bytes after the header, chunked?) or raise with what it said."""
        buf = b""
        while b"\r\n\r\n" not in buf and not buf.startswith(b"ICY 200 OK\r\n"):
            if self.stop_event.is_set():
                raise EOFError("stopped")
            try:
                chunk = sock.recv(4096)
            except socket.timeout:
                continue
            if not chunk:
                raise EOFError(f"the caster closed the connection during the handshake (said {buf[:80]!r})")
            buf += chunk
            if len(buf) > MAX_HEADER_BYTES:
                raise ValueError("no NTRIP answer in the first 16 KiB")
        if buf.startswith(b"ICY 200 OK\r\n"):
            head, _, rest = buf.partition(b"\r\n")
            if rest.startswith(b"\r\n"):
                rest = rest[2:]
            return rest, False
        head, _, rest = buf.partition(b"\r\n\r\n")
        status = head.split(b"\r\n", 1)[0].decode("latin-1")
        if status.startswith("SOURCETABLE"):
            raise ValueError(f"mount point {self.spec.mount!r} not on the caster (it sent its source table)")
        fields = status.split()
        if len(fields) < 2 or not fields[0].startswith("HTTP/") or fields[1] != "200":
            raise ValueError(f"the caster refused: {status!r}")
        chunked = b"transfer-encoding: chunked" in head.lower()
        return rest, chunked

    def _forward(self, data: bytes) -> None:
        for number, frame in self._framer.feed(data):
            ok = self.write_receiver(frame)
            with self._lock:
                if ok:
                    self.messages[number] += 1
                    self.bytes_forwarded += len(frame)
                    self._last_msg = self.clock.monotonic()
                else:
                    self.rejected["receiver not connected: message not delivered"] += 1


class _Dechunker:
    """Incremental HTTP/1.1 chunked transfer decoding (NTRIP v2)."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self._left = 0  # bytes left in the current chunk (+2 for its CRLF when > 0)

    def feed(self, data: bytes) -> bytes:
        out = bytearray()
        buf = self._buf
        buf += data
        while buf:
            if self._left > 0:
                take = min(self._left, len(buf))
                out += buf[:take]
                del buf[:take]
                self._left -= take
                if self._left == 0:
                    self._left = -2  # the CRLF after the chunk
                continue
            if self._left < 0:
                if len(buf) < 2:
                    break
                del buf[:2]
                self._left = 0
                continue
            nl = buf.find(b"\r\n")
            if nl < 0:
                break
            size_text = bytes(buf[:nl]).split(b";")[0].strip()
            del buf[: nl + 2]
            try:
                size = int(size_text, 16)
            except ValueError:
                raise ValueError(f"bad chunk size {size_text[:20]!r} in the caster's stream") from None
            if size == 0:
                raise EOFError("the caster ended the stream")
            self._left = size
        return bytes(out)
