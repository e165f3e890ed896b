"""A small NTRIP caster on 127.0.0.1 and synthetic RTCM3 messages, for tests, benchmarks and bench rigs.

:class:`LocalCaster` serves one mount point (v1 ``ICY 200 OK`` or v2 HTTP
chunked, chosen by the client's request), checks HTTP Basic credentials,
streams a list of RTCM3 frames at a fixed period (looping), and records every
request and every GGA line a client uploads. ``drop_clients()`` closes the
connections (a caster restart, for reconnect tests). ``GET /`` answers the
source table (v1 ``SOURCETABLE 200 OK``, v2 ``200`` + ``gnss/sourcetable``),
and so does a request for a mount point it does not have (as NTRIP 2.0
casters do, with ``200``). ``tls``: an ``ssl.SSLContext`` (server side) for
an ``ntrips://`` caster; ``sourcetable=False``: ``GET /`` is a 404 (a caster
that hides its table).

:func:`synthetic_rtcm` builds valid RTCM3 frames (CRC-24Q) with numpy's
seeded generator: 1005/1006 station coordinates around a given ECEF point
and 4094 (proprietary) messages with random payload, so the bytes are
realistic in size and framing; pyrtcm parses every one. No RTCM recording
ships with rtkdr, hence the synthetic messages.
"""

from __future__ import annotations

import base64
import socket
import ssl
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from rtkdr.io.readers.framing import RTCM_PREAMBLE, Framer


class _Bits:
    def __init__(self) -> None:
        self.v = 0
        self.n = 0

    def put(self, value: int, width: int) -> None:
        self.v = (self.v << width) | (value & ((1 << width) - 1))
        self.n += width

    def bytes(self) -> bytes:
        pad = (-self.n) % 8
        return (self.v << pad).to_bytes((self.n + pad) // 8, "big")


def rtcm_frame(payload: bytes) -> bytes:
    """Preamble + length + payload + CRC-24Q."""
    from pyrtcm import calc_crc24q

    if len(payload) > 1023:
        raise ValueError("an RTCM3 payload holds at most 1023 bytes")
    head = bytes([RTCM_PREAMBLE, (len(payload) >> 8) & 0x03, len(payload) & 0xFF]) + payload
    return head + calc_crc24q(head).to_bytes(3, "big")


def station_message(number: int, station_id: int, ecef_m: tuple[float, float, float], antenna_height_m: float = 0.0) -> bytes:
    """RTCM 1005 (or 1006, with the antenna height) for a reference station at ``ecef_m``."""
    if number not in (1005, 1006):
        raise ValueError("station_message builds 1005 or 1006")
    b = _Bits()
    b.put(number, 12)
    b.put(station_id, 12)
    b.put(0, 6)  # ITRF realisation year
    b.put(1, 1)
    b.put(1, 1)
    b.put(1, 1)  # GPS, GLONASS, Galileo
    b.put(0, 1)  # physical reference station
    b.put(round(ecef_m[0] * 1e4), 38)
    b.put(0, 1)
    b.put(0, 1)
    b.put(round(ecef_m[1] * 1e4), 38)
    b.put(0, 2)
    b.put(round(ecef_m[2] * 1e4), 38)
    if number == 1006:
        b.put(round(antenna_height_m * 1e4), 16)
    return rtcm_frame(b.bytes())


def proprietary_message(payload_len: int, rng: np.random.Generator) -> bytes:
    """RTCM 4094 (proprietary) with random bytes after the 12-bit number: the size of an MSM observation set."""
    body = bytearray(rng.integers(0, 256, size=payload_len, dtype=np.uint8).tobytes())
    body[0] = 4094 >> 4
    body[1] = ((4094 & 0x0F) << 4) | (body[1] & 0x0F)
    return rtcm_frame(bytes(body))


def synthetic_rtcm(n_epochs: int, seed: int, ecef_m: tuple[float, float, float] = (-2707000.0, -4260000.0, 3885000.0)) -> list[bytes]:
    """Per epoch: one 1005 or 1006 (alternating) and one 4094 of 100-400 bytes; deterministic for a seed."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n_epochs):
        jitter = rng.normal(0.0, 0.001, 3)
        pos = (ecef_m[0] + jitter[0], ecef_m[1] + jitter[1], ecef_m[2] + jitter[2])
        out.append(station_message(1005 if k % 2 == 0 else 1006, 42, pos, 1.5))
        out.append(proprietary_message(int(rng.integers(100, 400)), rng))
    return out


@dataclass
class _Client:
    sock: socket.socket
    chunked: bool
    framer: Framer = field(default_factory=lambda: Framer(kinds=("nmea",)))  # GGA lines may span two reads


class LocalCaster:
    """One mount point on ``127.0.0.1:port`` (0 = a free port) serving ``frames`` every ``period_s`` (one epoch = ``per_epoch`` frames)."""

    def __init__(self, frames: list[bytes], mount: str = "RTKDR", user: str = "", password: str = "",
                 period_s: float = 0.1, per_epoch: int = 2, port: int = 0, loop: bool = True,
                 tls: ssl.SSLContext | None = None, sourcetable: bool = True):
        self.frames = frames
        self.tls = tls
        self.sourcetable = sourcetable
        self.mount = mount
        self.auth = base64.b64encode(f"{user}:{password}".encode()).decode() if user else ""
        self.period_s = period_s
        self.per_epoch = per_epoch
        self.loop = loop
        self.sock = socket.create_server(("127.0.0.1", port))
        self.sock.settimeout(0.05)
        self.port = int(self.sock.getsockname()[1])
        self.requests: list[bytes] = []  # mount point requests (GET /MOUNT or any other mount)
        self.table_requests = 0  # GET / (the source table)
        self.connections = 0  # TCP connections accepted (with or without a request)
        self.refused: list[str] = []
        self.gga: list[bytes] = []
        self.sent_frames = 0
        self.sent_bytes = bytearray()  # every RTCM byte sent, in order (tests compare with the receiver's)
        self._clients: list[_Client] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._paused = threading.Event()
        self._threads = [threading.Thread(target=self._accept, name="caster-accept"),
                         threading.Thread(target=self._serve, name="caster-serve")]
        for t in self._threads:
            t.start()

    @property
    def url_host(self) -> str:
        return f"127.0.0.1:{self.port}"

    def _accept(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self.sock.accept()
            except (socket.timeout, OSError):
                continue
            conn.settimeout(2.0)
            with self._lock:
                self.connections += 1
            if self.tls is not None:
                try:
                    conn = self.tls.wrap_socket(conn, server_side=True)
                except (ssl.SSLError, OSError):
                    self.refused.append("tls handshake failed")
                    conn.close()
                    continue
            try:
                head = b""
                while b"\r\n\r\n" not in head and len(head) < 8192:
                    chunk = conn.recv(4096)
                    if not chunk:
                        break
                    head += chunk
                    if not b"GET ".startswith(head[:4]) and not head.startswith(b"GET "):
                        break  # not an HTTP GET (a TLS hello to a plain caster): answered 400 at once
            except OSError:
                conn.close()
                continue
            with self._lock:
                if head.split(b" ")[1:2] == [b"/"]:
                    self.table_requests += 1
                else:
                    self.requests.append(head)
            reply, client = self._answer(head, conn)
            try:
                conn.sendall(reply)
            except OSError:
                conn.close()
                continue
            if client is None:
                conn.close()
                continue
            conn.settimeout(0.0)
            with self._lock:
                self._clients.append(client)

    def _answer(self, head: bytes, conn: socket.socket) -> tuple[bytes, _Client | None]:
        lines = head.decode("latin-1").split("\r\n")
        parts = lines[0].split()
        headers = {k.strip().lower(): v.strip() for k, _, v in (ln.partition(":") for ln in lines[1:] if ":" in ln)}
        v2 = headers.get("ntrip-version", "").lower() == "ntrip/2.0"
        if len(parts) < 2 or parts[0] != "GET":
            self.refused.append("bad request")
            return b"HTTP/1.1 400 Bad Request\r\n\r\n", None
        if parts[1] == "/":
            if not self.sourcetable:
                return b"HTTP/1.1 404 Not Found\r\n\r\n", None
            return self._table(v2), None
        if parts[1].lstrip("/") != self.mount:
            self.refused.append(f"unknown mount {parts[1]}")
            return self._table(v2), None
        if self.auth and headers.get("authorization", "") != f"Basic {self.auth}":
            self.refused.append("bad credentials")
            return b"HTTP/1.1 401 Unauthorized\r\nWWW-Authenticate: Basic realm=\"rtkdr\"\r\n\r\n", None
        if v2:
            return (b"HTTP/1.1 200 OK\r\nNtrip-Version: Ntrip/2.0\r\nContent-Type: gnss/data\r\n"
                    b"Transfer-Encoding: chunked\r\n\r\n"), _Client(conn, True)
        return b"ICY 200 OK\r\n", _Client(conn, False)

    def _table(self, v2: bool) -> bytes:
        """The source table: one STR line for the mount point."""
        body = (f"STR;{self.mount};rtkdr;RTCM 3.3;1005(1),1006(1),4094(1);2;GPS+GLO+GAL;rtkdr;USA;37.72;-122.47;1;0;"
                f"rtkdr LocalCaster;none;{'B' if self.auth else 'N'};N;9600;\r\nENDSOURCETABLE\r\n").encode()
        first = b"HTTP/1.1 200 OK\r\nNtrip-Version: Ntrip/2.0\r\nContent-Type: gnss/sourcetable\r\n" if v2 else \
            b"SOURCETABLE 200 OK\r\nContent-Type: text/plain\r\n"
        return first + f"Content-Length: {len(body)}\r\n\r\n".encode() + body

    def _serve(self) -> None:
        k = 0
        next_t = time.monotonic()
        while not self._stop.is_set():
            next_t += self.period_s
            self._stop.wait(max(0.0, next_t - time.monotonic()))
            self._read_gga()
            if self._paused.is_set():
                continue
            with self._lock:
                clients = list(self._clients)
            if not clients:
                continue  # frames go out only while someone listens: the receiver gets the sequence from its start
            if k >= len(self.frames):
                if not self.loop:
                    continue
                k = 0
            epoch = b"".join(self.frames[k:k + self.per_epoch])
            n = len(self.frames[k:k + self.per_epoch])
            k += self.per_epoch
            for c in clients:
                data = f"{len(epoch):X}\r\n".encode() + epoch + b"\r\n" if c.chunked else epoch
                try:
                    c.sock.setblocking(True)
                    c.sock.settimeout(1.0)
                    c.sock.sendall(data)
                    c.sock.settimeout(0.0)
                except OSError:
                    self._remove(c)
            with self._lock:
                self.sent_frames += n
                self.sent_bytes += epoch

    def _read_gga(self) -> None:
        with self._lock:
            clients = list(self._clients)
        for c in clients:
            try:
                data = c.sock.recv(4096)
            except (BlockingIOError, socket.timeout, ssl.SSLWantReadError):
                continue
            except OSError:
                self._remove(c)
                continue
            if not data:
                self._remove(c)
                continue
            sentences = [s.raw + b"\r\n" for line in c.framer.feed(data) for s in line.nmea.sentences if s.ok]
            with self._lock:
                self.gga += sentences

    def _remove(self, c: _Client) -> None:
        with self._lock:
            if c in self._clients:
                self._clients.remove(c)
        c.sock.close()

    @property
    def n_clients(self) -> int:
        with self._lock:
            return len(self._clients)

    def pause(self, paused: bool = True) -> None:
        """Stop (or resume) sending: corrections age grows while paused."""
        if paused:
            self._paused.set()
        else:
            self._paused.clear()

    def drop_clients(self) -> None:
        """Close every client connection (a caster restart)."""
        with self._lock:
            clients, self._clients = self._clients, []
        for c in clients:
            c.sock.close()

    def close(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(5)
        self.drop_clients()
        self.sock.close()

    def __enter__(self) -> "LocalCaster":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
