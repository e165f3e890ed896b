"""Serving the studio: loopback only unless told otherwise, then uvicorn."""

from __future__ import annotations

import ipaddress
import socket

LOOPBACK_NAMES = frozenset({"localhost", "localhost.localdomain", "ip6-localhost"})


class BindRefused(ValueError):
    """A non-loopback address without --allow-remote."""


def is_loopback(host: str) -> bool:
    """127.0.0.0/8, ::1 or a name for them; a hostname is resolved (every address must be loopback)."""
    if host in LOOPBACK_NAMES:
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        pass
    try:
        infos = socket.getaddrinfo(host, None)
    except socket.gaierror:
        return False
    return bool(infos) and all(ipaddress.ip_address(i[4][0]).is_loopback for i in infos)


def check_bind(host: str, allow_remote: bool) -> None:
    """Refuse to serve beyond this machine unless asked to: the studio has no authentication."""
    if not is_loopback(host) and not allow_remote:
        raise BindRefused(
            f"refusing to bind {host}: the studio has no authentication and anyone who can reach {host} could read "
            "your drives and run jobs. It binds 127.0.0.1 by default; pass --allow-remote to serve on another address "
            "anyway (or use an SSH tunnel: ssh -L 8050:127.0.0.1:8050 HOST)"
        )


def allowed_hosts(host: str, allow_remote: bool) -> list[str] | None:
    """Host names to serve: on a loopback bind (IPv4, IPv6 or a name) only this machine's loopback names and the bound
    name (no DNS rebinding); on a remote bind any (the start's token guards the API there)."""
    from rtkdr.studio.guard import loopback_hosts

    if allow_remote and not is_loopback(host):
        return None
    return sorted(loopback_hosts(host))


def page_url(host: str, port: int, token: str) -> str:
    """The URL to open: the page with the start's token (the page sends it with every API call)."""
    shown = f"[{host}]" if ":" in host and not host.startswith("[") else host
    return f"http://{shown}:{port}/?token={token}"


def serve(app, host: str = "127.0.0.1", port: int = 8050, allow_remote: bool = False, log_level: str = "warning") -> None:
    check_bind(host, allow_remote)
    import uvicorn

    uvicorn.run(app, host=host, port=port, log_level=log_level)
