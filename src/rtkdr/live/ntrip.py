"""RTK corrections for ``rtkdr live``: an NTRIP client whose RTCM3 goes to the receiver's port.

``--ntrip ntrip://user@caster:2101/MOUNT`` or ``ntrips://`` (TLS); the URL,
its options and where the password comes from (``--ntrip-password-file``,
``$RTKDR_NTRIP_PASSWORD``, ``~/.netrc``; never printed) are
:mod:`rtkdr.live.ntrip_url`. The client thread:

* reads the caster's source table first (``GET /``) and checks the mount
  point is in it: a missing one is said with what the caster has, and is a
  refusal (below). A caster whose table cannot be read (some hide it) is
  asked for the mount point anyway;
* sends the NTRIP request (v2: ``GET /MOUNT HTTP/1.1`` + ``Ntrip-Version:
  Ntrip/2.0``; v1: ``GET /MOUNT HTTP/1.0``) with HTTP Basic authentication,
  and accepts ``ICY 200 OK`` (v1) or ``HTTP/1.x 200`` with a data stream (v2,
  chunked transfer decoded). A source table instead of the stream (v1
  ``SOURCETABLE 200 OK``; v2 ``200`` with ``Content-Type: gnss/sourcetable``,
  as NTRIP 2.0 answers an unknown mount point), 401, 403, 404, a refused
  connection before any stream (nothing listens: a wrong port; after a
  stream it is a caster restart, bridged with the short backoff below), or a failed TLS handshake or
  certificate is a *refusal*: retried with a backoff from
  ``refused_min_s`` doubling to ``refused_max_s`` (minutes; a caster bans a
  client that hammers it), and after ``max_refusals`` in a row the client
  stops, state ``ended``, its last error saying why and what to fix;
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
  when an established stream closes, fails or goes silent for ``silence_s``,
  or the network is not there (no DNS, unreachable, time-outs: a car's modem
  comes and goes, so these never stop the client). The backoff restarts from
  its minimum only after a connection that delivered corrections.

While the link is down (state not ``connected``) the corrections are
``lost`` (``RTKDR_STATUS.CORRECTIONS``, Foxglove's status). Correction age =
loop-clock time since the last message was written to the receiver: in the
status line, ``RTKDR_GNSS.CORR_AGE`` on CAN, and the age-of-differential
field of the NMEA GGA output.

pygnssutils' ``GNSSNTRIPClient`` was weighed and not used: it stops at once
on a 401/404 (no backoff, no count) and retries socket errors on a fixed
``interval * 2**n`` with ``time.sleep`` (a stop waits it out); it reads
either the source table or a stream per run, not the table then the
stream; it parses the response header from the first ``recv`` alone; it
writes what its parser yields, not CRC-checked whole frames in order; and
it pulls in pyspartn, certifi and paho-mqtt for the car.
"""

from __future__ import annotations

import math
import socket
import ssl
import threading
from collections import Counter, deque
from typing import Any, Callable

from rtkdr.io.readers.framing import BadFrame, Framer, RtcmFrame
from rtkdr.live.clock import Clock
from rtkdr.live.ntrip_http import (CONNECT_TIMEOUT_S, READ_TIMEOUT_S, Dechunker, Refused, header_value, is_ok,
                                   is_sourcetable, read_head, read_sourcetable, refusal_text, request_bytes,
                                   sourcetable_mounts, status_line)
from rtkdr.live.ntrip_url import NtripUrl, NtripUrlError, parse_ntrip_url, redact_url
from rtkdr.live.status import CorrectionStatus, SourceState

__all__ = ["NtripClient", "NtripUrl", "NtripUrlError", "RtcmFramer", "parse_ntrip_url", "redact_url", "request_bytes"]

REFUSED_MIN_S = 5.0
REFUSED_MAX_S = 300.0
MAX_REFUSALS = 8  # 5+10+20+...+300 s: about 10 min of tries before the client stops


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


def _tls_context(spec: NtripUrl) -> ssl.SSLContext:
    """The system's CAs, or only ``?ca=`` (a caster with its own CA); certificate and host name checked."""
    try:
        return ssl.create_default_context(cafile=spec.ca_file or None)
    except (ssl.SSLError, OSError) as exc:
        raise NtripUrlError(f"--ntrip {spec.redacted()}: ?ca={spec.ca_file}: not a PEM certificate ({exc})") from None


class NtripClient(threading.Thread):
    """The NTRIP client thread (see the module docstring).

    ``url``: an ``ntrip://`` / ``ntrips://`` string or a parsed :class:`NtripUrl`
    (the CLI parses it with the password sources). ``write_receiver(bytes) ->
    bool`` writes to the receiver (False: not connected now; the message is
    counted as not delivered). ``gga_for(o)`` gives the GGA sentence of an
    output (the loop's NMEA formatting). Times in seconds.
    """

    def __init__(self, url: str | NtripUrl, write_receiver: Callable[[bytes], bool], clock: Clock, gga_every_s: float,
                 gga_for: Callable[[Any], bytes], reconnect_min_s: float = 0.5, reconnect_max_s: float = 30.0,
                 silence_s: float = 10.0, refused_min_s: float = REFUSED_MIN_S, refused_max_s: float = REFUSED_MAX_S,
                 max_refusals: int = MAX_REFUSALS):
        super().__init__(name="rtkdr-live-ntrip", daemon=False)
        self.spec = url if isinstance(url, NtripUrl) else parse_ntrip_url(url)
        self.url = self.spec.redacted()  # never the password in a status line or log
        self.write_receiver = write_receiver
        self.clock = clock
        self.gga_every_s = self.spec.gga_every_s if self.spec.gga_every_s is not None else gga_every_s
        self.gga_for = gga_for
        self.reconnect_min_s, self.reconnect_max_s = reconnect_min_s, reconnect_max_s
        self.silence_s = silence_s
        self.refused_min_s, self.refused_max_s, self.max_refusals = refused_min_s, refused_max_s, max(1, int(max_refusals))
        self.stop_event = threading.Event()
        self._lock = threading.Lock()
        self._state = SourceState.RECONNECTING
        self.connects = 0
        self.disconnects = 0
        self.attempts = 0  # TCP connections tried (source table and stream requests)
        self.refusals = 0  # in a row (reset by a connection that delivered corrections)
        self.waits: deque[float] = deque(maxlen=64)  # the last backoff waits, in order [s] (what a caster sees of us)
        self.table_mounts: tuple[str, ...] | None = None  # the caster's mount points, once its table was read
        self.bytes_forwarded = 0
        self.messages: Counter = Counter()
        self.rejected: Counter = Counter()
        self.gga_sent = 0
        self._last_msg = -math.inf  # loop clock
        self.last_error = ""
        self._position: Any = None
        self._framer = RtcmFramer()
        self._tls = _tls_context(self.spec) if self.spec.tls else None

    # ------------------------------------------------------------------ loop side
    def position(self, o: Any) -> None:
        """The latest output (the GGA upload uses it; called by the estimator thread)."""
        self._position = o

    def age_s(self) -> float:
        return self.clock.monotonic() - self._last_msg

    @property
    def state(self) -> SourceState:
        return self._state

    @property
    def mount(self) -> str:
        return self.spec.mount

    @property
    def lost(self) -> bool:
        """No link to the caster now (reconnecting or stopped): the receiver gets no corrections."""
        return self._state != SourceState.CONNECTED

    def snapshot(self) -> CorrectionStatus:
        with self._lock:
            rejected = dict(self.rejected)
            for k, v in self._framer.rejected.items():
                rejected[k] = rejected.get(k, 0) + v
            return CorrectionStatus(
                state=self._state, url=self.url, connects=self.connects, disconnects=self.disconnects,
                bytes_forwarded=self.bytes_forwarded, messages=dict(self.messages), rejected=rejected,
                gga_sent=self.gga_sent, age_s=self.age_s(), last_error=self.last_error, mount=self.spec.mount,
            )

    def stop(self) -> None:
        self.stop_event.set()

    def refusal_wait_s(self, n: int) -> float:
        """The wait after the n-th refusal in a row [s]: ``refused_min_s`` doubling to ``refused_max_s``."""
        return min(self.refused_max_s, self.refused_min_s * 2.0 ** (n - 1))

    # ------------------------------------------------------------------ thread
    def _lost(self, why: str, state: SourceState = SourceState.RECONNECTING) -> None:
        with self._lock:
            if self._state == SourceState.CONNECTED:
                self.disconnects += 1
            self._state = state
            self.last_error = why[:300]

    def run(self) -> None:
        attempt = 0
        need_table = True  # at the start and after each refusal: a caster restart is bridged without it
        while not self.stop_event.is_set():
            delivered = self.bytes_forwarded
            wait = None
            try:
                if need_table:
                    self._check_table()
                    need_table = False
                sock = self._open()
                try:
                    self._session(sock)
                finally:
                    sock.close()
            except Refused as exc:
                need_table = True
                self.refusals += 1
                if self.refusals >= self.max_refusals:
                    self._lost(f"stopped after {self.refusals} refusals in a row: {exc}; fix it and restart", SourceState.ENDED)
                    return
                wait = self.refusal_wait_s(self.refusals)
                self._lost(f"{exc} (refusal {self.refusals} of {self.max_refusals}, next try in {wait:.0f} s)")
            except (OSError, EOFError, ValueError) as exc:
                self._lost(str(exc) or type(exc).__name__)
            if self.stop_event.is_set():
                break
            if self.bytes_forwarded > delivered:
                attempt, self.refusals = 0, 0  # it worked for a while: the backoff starts again from its minimum
            if wait is None:
                wait = min(self.reconnect_max_s, self.reconnect_min_s * (2.0 ** min(attempt, 30)))
                attempt += 1
            self.waits.append(wait)
            if self.stop_event.wait(wait):
                break

    def _open(self) -> socket.socket:
        """A connection to the caster (TLS for ntrips://); Refused when nothing listens or TLS fails."""
        host, port = self.spec.host, self.spec.port
        self.attempts += 1
        try:
            sock = socket.create_connection((host, port), timeout=CONNECT_TIMEOUT_S)
        except ConnectionRefusedError:
            if self.connects:  # it worked before: the caster restarting, bridged with the short backoff
                raise OSError(f"connection refused by {host}:{port} (the caster restarting?)") from None
            raise Refused(f"nothing listens on {host}:{port} (connection refused: a wrong port, or the caster is down)") from None
        except OSError as exc:
            raise OSError(f"cannot connect to {host}:{port}: {exc.strerror or exc}") from None
        if self._tls is None:
            return sock
        try:
            return self._tls.wrap_socket(sock, server_hostname=host)
        except ssl.SSLCertVerificationError as exc:
            sock.close()
            raise Refused(f"TLS: the certificate of {host}:{port} is not trusted ({exc.verify_message}); "
                          "a caster with its own CA: ?ca=/path/ca.pem") from None
        except ssl.SSLError as exc:
            sock.close()
            raise Refused(f"TLS handshake with {host}:{port} failed ({exc.reason}): "
                          "not a TLS caster? (ntrip:// is plain)") from None
        except OSError:
            sock.close()
            raise

    def _check_table(self) -> None:
        """Read the source table; Refused if it lists mount points and not ours."""
        sock = self._open()
        try:
            sock.settimeout(READ_TIMEOUT_S)
            sock.sendall(request_bytes(self.spec, "/"))
            try:
                status, text = read_sourcetable(sock, self.stop_event)
            except (EOFError, ValueError, ConnectionResetError):
                return  # no table from this caster: ask for the mount point anyway
        finally:
            sock.close()
        if text is None:
            return
        mounts = sourcetable_mounts(text)
        self.table_mounts = tuple(mounts)
        if mounts and self.spec.mount not in mounts:
            listed = ", ".join(mounts[:6]) + (f", ... ({len(mounts)} in all)" if len(mounts) > 6 else "")
            raise Refused(f"mount point {self.spec.mount!r} is not in the caster's source table (it has: {listed})")

    def _session(self, sock: socket.socket) -> None:
        sock.settimeout(READ_TIMEOUT_S)
        sock.sendall(request_bytes(self.spec))
        pending, chunked = self._handshake(sock)
        dechunk = Dechunker() if chunked else None
        self._framer = RtcmFramer()  # a new stream: half a message from the last one is never joined
        with self._lock:
            self.connects += 1
            self._state = SourceState.CONNECTED
            self.last_error = ""
        last_rx = self.clock.monotonic()
        next_gga = self.clock.monotonic()  # at once: a VRS caster sends nothing before it has a position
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
            if dechunk is not None and dechunk.ended:
                raise EOFError("the caster ended the stream")

    def _handshake(self, sock: socket.socket) -> tuple[bytes, bool]:
        """Read the caster's answer; (bytes after the header, chunked?), or raise Refused with what it said."""
        try:
            head, rest = read_head(sock, self.stop_event)
        except ValueError as exc:
            raise Refused(f"not an NTRIP caster: {exc}") from None
        except EOFError as exc:
            if self.stop_event.is_set():
                raise
            raise Refused(str(exc)) from None  # closed without a word: how some casters refuse credentials
        except ConnectionResetError:
            raise Refused("the caster reset the connection without an answer "
                          "(plain ntrip:// to a TLS caster? ntrips://)") from None
        status = status_line(head)
        if is_sourcetable(head):
            raise Refused(f"mount point {self.spec.mount!r} not on the caster (it sent its source table)")
        if not (status.startswith("HTTP/") or status.startswith("ICY")):
            raise Refused(f"not an NTRIP caster: it answered {status[:60]!r}")
        if not is_ok(head):
            raise Refused(refusal_text(status))
        return rest, "chunked" in header_value(head, b"transfer-encoding")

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
