"""The studio's front door (ASGI middleware): Host and Origin checked, the start's token required, the body's size limited.

Checked in this order, before any route runs and before a byte of the body
is read past the limit:

1. **Host** (400): on a loopback bind only the names of this machine's
   loopback (``127.0.0.1``, ``[::1]``, ``localhost``, the bound name), IPv4,
   IPv6 and names alike; a page that rebinds its own DNS name to 127.0.0.1
   sends its own name and is refused.
2. **Origin** (403): a request that says where it comes from must come from
   the studio's own origin (scheme, host and port of its Host header); another
   site's page, a sandboxed frame (``null``) or a file are refused.
3. **Token** (403): every ``/api/`` and ``/video/`` request carries the token
   made at this start (header ``x-rtkdr-token``, or ``?token=`` for what a
   page cannot add a header to: the video element); the page reads it from the
   URL ``rtkdr studio`` prints, as Jupyter's does.
4. **Size** (413): a body longer than ``max_body_bytes`` (the Content-Length
   said, or counted while it arrives) is refused without being parsed.
"""

from __future__ import annotations

import hmac
import ipaddress
import json
import secrets
from collections.abc import Iterable
from urllib.parse import parse_qs, urlsplit

TOKEN_HEADER = "x-rtkdr-token"
TOKEN_QUERY = "token"
MAX_BODY_BYTES = 1 << 20  # 1 MiB: the largest legitimate body is a parameter TOML (~10 kB)
PROTECTED_PREFIXES: tuple[str, ...] = ("/api/", "/video/")
LOOPBACK_HOSTS = frozenset({"127.0.0.1", "::1", "localhost"})


def new_token() -> str:
    """A random token (256 bits, URL-safe), new at every start."""
    return secrets.token_urlsafe(32)


def host_name(header: str) -> str | None:
    """The host of a Host header or an authority, lower case, without port or IPv6 brackets; None when malformed.

    ``127.0.0.1:8050`` -> ``127.0.0.1``; ``[::1]:8050`` -> ``::1``; ``LocalHost`` -> ``localhost``.
    """
    h = header.strip().lower()
    if not h:
        return None
    if h.startswith("["):
        end = h.find("]")
        if end < 0 or (h[end + 1:] and not (h[end + 1] == ":" and h[end + 2:].isdigit())):
            return None
        name = h[1:end]
        try:
            return str(ipaddress.IPv6Address(name))
        except ValueError:
            return None
    name, _, port = h.partition(":")
    if port and not port.isdigit() or ":" in port:
        return None
    return name or None


def loopback_hosts(bind_host: str) -> frozenset[str]:
    """The Host names a loopback bind answers: this machine's loopback names and the bound name itself."""
    bound = host_name(bind_host if ":" not in bind_host or bind_host.startswith("[") else f"[{bind_host}]")
    return LOOPBACK_HOSTS | ({bound} if bound else set())


def _json_error(status: int, message: str) -> tuple[int, bytes]:
    return status, json.dumps({"error": message}).encode()


class Guard:
    """ASGI middleware doing the four checks of the module docstring; everything else passes through unchanged.

    allowed_hosts: the Host names served (from :func:`loopback_hosts`), None: any (a remote bind: the token guards it).
    """

    def __init__(self, app, token: str, allowed_hosts: Iterable[str] | None, max_body_bytes: int = MAX_BODY_BYTES):
        self.app = app
        self.token = token.encode()
        self.allowed = frozenset(allowed_hosts) if allowed_hosts is not None else None
        self.max_body_bytes = max_body_bytes

    def refusal(self, scope) -> tuple[int, bytes] | None:
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope.get("headers", [])}
        host_header = headers.get("host", "")
        host = host_name(host_header)
        if host is None or (self.allowed is not None and host not in self.allowed):
            return _json_error(400, f"Host {host_header!r} is not served here: open the studio as http://127.0.0.1:PORT/ "
                                    "(or localhost, [::1]); another name pointing at this machine is refused")
        origin = headers.get("origin")
        if origin is not None:
            o = urlsplit(origin)
            if o.scheme not in ("http", "https") or o.netloc.lower() != host_header.strip().lower():
                return _json_error(403, f"cross-origin request from {origin!r} refused: the studio answers its own page only")
        path = scope.get("path", "")
        if path.startswith(PROTECTED_PREFIXES):
            given = headers.get(TOKEN_HEADER)
            if given is None:
                given = (parse_qs(scope.get("query_string", b"").decode("latin-1")).get(TOKEN_QUERY) or [""])[0]
            if not hmac.compare_digest(given.encode("utf-8", "replace"), self.token):
                return _json_error(403, "missing or wrong studio token: open the URL rtkdr studio printed at its start "
                                        "(it ends in ?token=...); the token is new at every start")
        length = headers.get("content-length")
        if length is not None:
            if not length.strip().isdigit():
                return _json_error(400, f"Content-Length {length!r} is not a number of bytes")
            if int(length) > self.max_body_bytes:
                return self.too_large()
        return None

    def too_large(self) -> tuple[int, bytes]:
        return _json_error(413, f"request body larger than {self.max_body_bytes} bytes refused unread "
                                "(the studio's requests are parameter edits and TOML files of a few kB)")

    @staticmethod
    async def _answer(send, status: int, body: bytes) -> None:
        await send({"type": "http.response.start", "status": status,
                    "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()),
                                (b"connection", b"close")]})
        await send({"type": "http.response.body", "body": body})

    async def __call__(self, scope, receive, send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        refused = self.refusal(scope)
        if refused is not None:
            await self._answer(send, *refused)
            return
        if scope.get("method", "GET") in ("GET", "HEAD", "OPTIONS"):
            await self.app(scope, receive, send)
            return
        # a body without a Content-Length (chunked) is counted as it arrives: buffered up to the limit, then handed on
        chunks: list[bytes] = []
        size = 0
        while True:
            message = await receive()
            if message["type"] == "http.disconnect":
                return
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > self.max_body_bytes:
                await self._answer(send, *self.too_large())
                return
            chunks.append(chunk)
            if not message.get("more_body", False):
                break
        body = b"".join(chunks)
        delivered = False

        async def replay():
            nonlocal delivered
            if not delivered:
                delivered = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        await self.app(scope, replay, send)
