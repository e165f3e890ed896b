"""A WebSocket front door that maps subprotocol names: ``foxglove.websocket.v1`` clients to the SDK's ``foxglove.sdk.v1``.

foxglove-sdk (0.30) accepts only the subprotocol ``foxglove.sdk.v1`` and
answers HTTP 400 to a client that offers the standard, older name
``foxglove.websocket.v1`` (Lichtblick, older Foxglove apps and
``foxglove-websocket`` clients), although the messages on the wire are the
same protocol (the SDK's is the renamed one). So :class:`SubprotocolProxy`
listens on the user's address, reads each client's HTTP upgrade request,
rewrites an offered alias to the name the server knows (only when the client
did not offer the server's name itself), forwards the request to the SDK
server on an internal loopback port, writes the alias back into the
``Sec-WebSocket-Protocol`` of the answer (the client must get a name it
offered; ``Sec-WebSocket-Accept`` depends on the key only, so it stays
valid), then relays the bytes both ways untouched. A slow client blocks only
its own relay thread; the SDK then queues and drops for it as it does for
a direct client, so the estimator never waits.
"""

from __future__ import annotations

import selectors
import socket
import threading

MAX_HEADER_BYTES = 16384
HANDSHAKE_TIMEOUT_S = 5.0
PROTOCOL_HEADER = b"sec-websocket-protocol"


def _split_header(buf: bytes) -> tuple[list[bytes], bytes] | None:
    """(header lines, bytes after the blank line), or None if the header is not complete yet."""
    head, sep, rest = buf.partition(b"\r\n\r\n")
    if not sep:
        return None
    return head.split(b"\r\n"), rest


def rewrite_offer(lines: list[bytes], aliases: dict[str, str]) -> tuple[list[bytes], str | None]:
    """Map an offered alias to the server's name; (lines, the alias used or None when nothing changed)."""
    offered = [t.strip().decode("latin-1") for ln in lines[1:] if ln.split(b":", 1)[0].strip().lower() == PROTOCOL_HEADER
               for t in ln.split(b":", 1)[1].split(b",")]
    if any(p in aliases.values() for p in offered):
        return lines, None  # the client speaks the server's name: nothing to do
    alias = next((p for p in offered if p in aliases), None)
    if alias is None:
        return lines, None
    out = lines[:1] + [ln for ln in lines[1:] if ln.split(b":", 1)[0].strip().lower() != PROTOCOL_HEADER]
    out.append(b"Sec-WebSocket-Protocol: " + aliases[alias].encode("latin-1"))
    return out, alias


def rewrite_answer(lines: list[bytes], alias: str) -> list[bytes]:
    """The server's chosen subprotocol replaced by the alias the client offered."""
    return [b"Sec-WebSocket-Protocol: " + alias.encode("latin-1")
            if k and ln.split(b":", 1)[0].strip().lower() == PROTOCOL_HEADER else ln for k, ln in enumerate(lines)]


def _read_header(sock: socket.socket) -> tuple[list[bytes], bytes]:
    buf = b""
    while (parts := _split_header(buf)) is None:
        chunk = sock.recv(4096)
        if not chunk:
            raise EOFError("closed during the handshake")
        buf += chunk
        if len(buf) > MAX_HEADER_BYTES:
            raise ValueError("no HTTP header in the first 16 KiB")
    return parts


class SubprotocolProxy:
    """Listen on ``host:port`` (0 = a free port: ``.port``) and front ``127.0.0.1:upstream_port``.

    ``aliases``: offered name -> the server's name. Counters: ``connections``
    (clients accepted), ``aliased`` (of them, mapped from an alias),
    ``failed`` (handshakes that did not complete: bad request, upstream gone).
    """

    def __init__(self, host: str, port: int, upstream_port: int, aliases: dict[str, str]):
        self.upstream_port = upstream_port
        self.aliases = dict(aliases)
        self.sock = socket.create_server((host, port))
        self.sock.settimeout(0.2)
        self.port = int(self.sock.getsockname()[1])
        self.connections = 0
        self.aliased = 0
        self.failed = 0
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._open: set[socket.socket] = set()
        self._accept_thread = threading.Thread(target=self._accept, name="rtkdr-ws-proxy", daemon=True)
        self._accept_thread.start()

    def _accept(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self.sock.accept()
            except (socket.timeout, OSError):
                continue
            with self._lock:
                self.connections += 1
                self._open.add(conn)
            threading.Thread(target=self._client, args=(conn,), name="rtkdr-ws-relay", daemon=True).start()

    def _client(self, conn: socket.socket) -> None:
        up = None
        try:
            conn.settimeout(HANDSHAKE_TIMEOUT_S)
            lines, rest = _read_header(conn)
            lines, alias = rewrite_offer(lines, self.aliases)
            up = socket.create_connection(("127.0.0.1", self.upstream_port), timeout=HANDSHAKE_TIMEOUT_S)
            with self._lock:
                self._open.add(up)
            up.sendall(b"\r\n".join(lines) + b"\r\n\r\n" + rest)
            answer, rest = _read_header(up)
            if alias is not None:
                answer = rewrite_answer(answer, alias)
                with self._lock:
                    self.aliased += 1
            conn.sendall(b"\r\n".join(answer) + b"\r\n\r\n" + rest)
        except (OSError, EOFError, ValueError):
            with self._lock:
                self.failed += 1
            self._close(conn, up)
            return
        self._relay(conn, up)

    def _relay(self, a: socket.socket, b: socket.socket) -> None:
        a.settimeout(None)
        b.settimeout(None)
        sel = selectors.DefaultSelector()
        sel.register(a, selectors.EVENT_READ, b)
        sel.register(b, selectors.EVENT_READ, a)
        try:
            while not self._stop.is_set():
                for key, _ in sel.select(timeout=0.5):
                    data = key.fileobj.recv(65536)
                    if not data:
                        return
                    key.data.sendall(data)
        except OSError:
            return
        finally:
            sel.close()
            self._close(a, b)

    def _close(self, *socks: socket.socket | None) -> None:
        for s in socks:
            if s is None:
                continue
            with self._lock:
                self._open.discard(s)
            try:
                s.shutdown(socket.SHUT_RDWR)  # wakes a relay thread blocked on it
            except OSError:
                pass
            try:
                s.close()
            except OSError:
                pass

    def close(self) -> None:
        self._stop.set()
        self._accept_thread.join(2)
        self.sock.close()
        with self._lock:
            socks = list(self._open)
        self._close(*socks)
