"""The HTTP side of NTRIP (1.0 and 2.0): requests, the caster's answer header, source tables, chunked transfer.

Used by :mod:`rtkdr.live.ntrip` (the client); no state of its own. Byte
strings in, byte strings or text out.
"""

from __future__ import annotations

import base64
import socket
import threading
import time

from rtkdr.live.ntrip_url import NtripUrl

MAX_HEADER_BYTES = 16384  # an HTTP/ICY response header longer than this is not an NTRIP caster
MAX_TABLE_BYTES = 1 << 20
READ_TIMEOUT_S = 0.2
CONNECT_TIMEOUT_S = 5.0
TABLE_TIMEOUT_S = 5.0
USER_AGENT = "NTRIP rtkdr-live/1"


class Refused(Exception):
    """The caster (or its host) said no in a way a retry soon will not change: counted towards ``max_refusals``."""


def _headers(u: NtripUrl, path: str) -> list[str]:
    host = f"[{u.host}]" if ":" in u.host else u.host  # an IPv6 literal
    lines = [f"GET {path} HTTP/1.1" if u.version == 2 else f"GET {path} HTTP/1.0",
             f"Host: {host}:{u.port}", f"User-Agent: {USER_AGENT}"]
    if u.version == 2:
        lines.append("Ntrip-Version: Ntrip/2.0")
    if u.user or u.password:
        token = base64.b64encode(f"{u.user}:{u.password}".encode()).decode("ascii")
        lines.append(f"Authorization: Basic {token}")
    lines.append("Connection: close")
    return lines


def request_bytes(u: NtripUrl, path: str | None = None) -> bytes:
    """The GET request for the mount point (or ``path``, e.g. ``/`` for the source table)."""
    return ("\r\n".join(_headers(u, path if path is not None else f"/{u.mount}")) + "\r\n\r\n").encode("ascii")


def status_line(head: bytes) -> str:
    return head.split(b"\r\n", 1)[0].decode("latin-1").strip()


def header_value(head: bytes, name: bytes) -> str:
    for line in head.split(b"\r\n")[1:]:
        k, _, v = line.partition(b":")
        if k.strip().lower() == name:
            return v.strip().decode("latin-1").lower()
    return ""


def refusal_text(status: str) -> str:
    """What an HTTP refusal means for the user."""
    code = status.split()[1] if len(status.split()) > 1 else ""
    hint = {"401": "check the user and password", "403": "this account may not use the mount point",
            "404": "check the mount point"}.get(code, "")
    return f"the caster refused: {status[:80]!r}" + (f" ({hint})" if hint else "")


def sourcetable_mounts(text: str) -> list[str]:
    """Mount points of the ``STR;`` lines of a source table."""
    return [ln.split(";")[1].strip() for ln in text.splitlines() if ln.startswith("STR;") and len(ln.split(";")) > 1]


def read_head(sock: socket.socket, stop: threading.Event, first: bytes = b"") -> tuple[bytes, bytes]:
    """Read up to the end of an answer header: (header without the blank line, bytes after it).

    ``ICY 200 OK`` (NTRIP 1.0) may come without a blank line. Raises
    ``EOFError`` when closed first, ``ValueError`` past 16 KiB.
    """
    buf = first
    while b"\r\n\r\n" not in buf and not buf.startswith(b"ICY 200 OK\r\n"):
        if stop.is_set():
            raise EOFError("stopped")
        try:
            chunk = sock.recv(4096)
        except socket.timeout:
            continue
        if not chunk:
            raise EOFError(f"the caster closed the connection without an answer (said {buf[:80]!r})")
        buf += chunk
        if len(buf) > MAX_HEADER_BYTES:
            raise ValueError("no NTRIP answer header in the first 16 KiB")
    if buf.startswith(b"ICY 200 OK\r\n"):
        head, _, rest = buf.partition(b"\r\n")
        return head, rest[2:] if rest.startswith(b"\r\n") else rest
    head, _, rest = buf.partition(b"\r\n\r\n")
    return head, rest


def is_sourcetable(head: bytes) -> bool:
    """A source table answer: v1 ``SOURCETABLE 200 OK``, or v2 ``200`` with ``Content-Type: gnss/sourcetable``."""
    return status_line(head).startswith("SOURCETABLE") or header_value(head, b"content-type").startswith("gnss/sourcetable")


def is_ok(head: bytes) -> bool:
    fields = status_line(head).split()
    return len(fields) >= 2 and (fields[0].startswith("HTTP/") or fields[0] in ("ICY", "SOURCETABLE")) and fields[1] == "200"


def read_sourcetable(sock: socket.socket, stop: threading.Event, timeout_s: float = TABLE_TIMEOUT_S) -> tuple[str, str | None]:
    """After a ``GET /`` request: (status line, the table text, or None if the answer is not a table)."""
    head, body = read_head(sock, stop)
    status = status_line(head)
    if not (is_ok(head) and is_sourcetable(head)):
        return status, None
    dechunk = Dechunker() if "chunked" in header_value(head, b"transfer-encoding") else None
    length = header_value(head, b"content-length")
    want = int(length) if length.isdigit() else None
    data, raw = b"", body
    deadline = time.monotonic() + timeout_s
    while True:
        data += dechunk.feed(raw) if dechunk is not None else raw
        complete = (dechunk is not None and dechunk.ended) or b"ENDSOURCETABLE" in data
        if complete or (want is not None and len(data) >= want) or len(data) > MAX_TABLE_BYTES:
            break
        if stop.is_set() or time.monotonic() > deadline:
            return status, None
        try:
            raw = sock.recv(65536)
        except socket.timeout:
            raw = b""
            continue
        if not raw:
            break
    return status, data.decode("latin-1")


class Dechunker:
    """Incremental HTTP/1.1 chunked transfer decoding (NTRIP v2)."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self._left = 0  # bytes left in the current chunk (+2 for its CRLF when > 0)
        self.ended = False  # the zero-size last chunk was read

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
                self.ended = True  # the last chunk: what came before it is returned, the rest ignored
                buf.clear()
                break
            self._left = size
        return bytes(out)
