"""The ``--ntrip`` URL and its password: parsed leniently, the password never in a message.

``ntrip://[user[:pass]@]host[:port]/MOUNT[?gga=10&version=2]`` (port 2101)
or ``ntrips://...`` (TLS, port 443; ``?ca=/path/ca.pem`` trusts a caster's
own CA instead of the system's). The user and password are everything before
the *last* ``@``, so a password may hold ``#``, ``/``, ``?`` or ``@`` as it
is (a standard URL parser would cut it at the ``#`` and show the rest as a
host or a port); percent-escapes (``%40``) are decoded.

The password, first match wins:

1. in the URL (visible in ``ps`` and in a unit file: better one of the next);
2. ``--ntrip-password-file FILE`` (its first line, taken verbatim);
3. the environment variable ``RTKDR_NTRIP_PASSWORD`` (systemd: ``EnvironmentFile=``
   or ``LoadCredential=`` + the file option);
4. ``~/.netrc`` (or ``$NETRC``): ``machine HOST login USER password PASS``;
   its login is the user when the URL names none.

A password in the URL and the file both given is refused (which one would win
is a guess). Every error message shows the URL through :func:`redact_url`.
"""

from __future__ import annotations

import math
import netrc
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping
from urllib.parse import parse_qs, unquote

PASSWORD_ENV = "RTKDR_NTRIP_PASSWORD"
DEFAULT_PORTS = {"ntrip": 2101, "ntrips": 443}
EXAMPLE = "ntrip://user@caster.example:2101/MOUNT (ntrips:// for TLS)"
OPTIONS = ("gga", "version", "ca")
_SCHEME = re.compile(r"^([A-Za-z][A-Za-z0-9+.-]*)://(.*)$", re.S)


class NtripUrlError(ValueError):
    """An --ntrip URL or password source rtkdr cannot use (the message says what would work, never the password)."""


@dataclass(frozen=True)
class NtripUrl:
    """The caster, mount point and credentials. ``password`` is left out of ``repr`` (tracebacks, logs)."""

    host: str
    port: int
    mount: str
    user: str = ""
    password: str = field(default="", repr=False)
    gga_every_s: float | None = None  # None: the session's default
    version: int = 2
    tls: bool = False
    ca_file: str = ""  # ntrips: trust this CA file instead of the system's
    password_source: str = ""  # "url" | "file" | "env" | "netrc" | "" (none)

    @property
    def scheme(self) -> str:
        return "ntrips" if self.tls else "ntrip"

    def redacted(self) -> str:
        auth = f"{self.user}:***@" if self.user or self.password else ""
        return f"{self.scheme}://{auth}{self.host}:{self.port}/{self.mount}"


def redact_url(url: str) -> str:
    """``url`` with everything after the user up to the last ``@`` replaced by ``***`` (for error messages)."""
    m = _SCHEME.match(url)
    head, rest = (m.group(1) + "://", m.group(2)) if m else ("", url)
    if "@" not in rest:
        return url
    userinfo, _, tail = rest.rpartition("@")
    user = userinfo.split(":", 1)[0]
    return f"{head}{user}:***@{tail}"


def _host_port(hostport: str, scheme: str, shown: str) -> tuple[str, int]:
    if hostport.startswith("["):  # IPv6 literal
        host, _, after = hostport[1:].partition("]")
        port_text = after[1:] if after.startswith(":") else ("" if not after else None)
        if port_text is None:
            raise NtripUrlError(f"--ntrip {shown}: expected [IPv6]:PORT, as in ntrip://[::1]:2101/MOUNT")
    else:
        host, sep, port_text = hostport.rpartition(":")
        if not sep:
            host, port_text = hostport, ""
    if not host:
        raise NtripUrlError(f"--ntrip {shown}: no caster host; expected {EXAMPLE}")
    if port_text == "":
        return host, DEFAULT_PORTS[scheme]
    if not port_text.isdigit() or not 0 < int(port_text) < 65536:
        raise NtripUrlError(f"--ntrip {shown}: the port {port_text!r} must be a number 1-65535, as in {EXAMPLE}")
    return host, int(port_text)


def _options(query: str, shown: str) -> dict[str, str]:
    opts = {k: v[-1] for k, v in parse_qs(query, keep_blank_values=True).items()}
    unknown = set(opts) - set(OPTIONS)
    if unknown:
        raise NtripUrlError(f"--ntrip {shown}: unknown option(s) {sorted(unknown)} (known: {', '.join(OPTIONS)})")
    return opts


def parse_ntrip_url(url: str, password_file: Path | None = None, env: Mapping[str, str] | None = None,
                    netrc_file: Path | None = None) -> NtripUrl:
    """Parse ``url`` and find its password (module docstring); every error is an :class:`NtripUrlError`.

    ``env``: the environment to read ``RTKDR_NTRIP_PASSWORD`` and ``NETRC``
    from (default ``os.environ``). ``netrc_file``: default ``$NETRC`` or ``~/.netrc``.
    """
    env = os.environ if env is None else env
    shown = redact_url(url)
    m = _SCHEME.match(url)
    scheme = m.group(1).lower() if m else ""
    if scheme not in DEFAULT_PORTS:
        raise NtripUrlError(f"--ntrip {shown}: expected {EXAMPLE}")
    rest = m.group(2)
    userinfo, at, hostpart = rest.rpartition("@")
    if not at:
        userinfo, hostpart = "", rest
    hostport, slash, path = hostpart.partition("/")
    mount, _, query = path.partition("?")
    host, port = _host_port(hostport, scheme, shown)
    mount = unquote(mount)
    if not slash or not mount or "/" in mount:
        raise NtripUrlError(f"--ntrip {shown}: expected {EXAMPLE} (host and one mount point)")
    if not mount.isascii() or any(c.isspace() or not c.isprintable() for c in mount):
        raise NtripUrlError(f"--ntrip {shown}: the mount point {mount!r} must be plain ASCII without spaces")
    opts = _options(query, shown)
    gga = None
    if "gga" in opts:
        try:
            gga = float(opts["gga"])
        except ValueError:
            raise NtripUrlError(f"--ntrip {shown}: gga must be seconds (0 = never)") from None
        if not (gga >= 0 and math.isfinite(gga)):
            raise NtripUrlError(f"--ntrip {shown}: gga must be >= 0 seconds")
    version = opts.get("version", "2")
    if version not in ("1", "2"):
        raise NtripUrlError(f"--ntrip {shown}: version must be 1 or 2")
    ca = opts.get("ca", "")
    if ca and scheme != "ntrips":
        raise NtripUrlError(f"--ntrip {shown}: ?ca= is for ntrips:// (TLS)")
    if ca and not Path(ca).is_file():
        raise NtripUrlError(f"--ntrip {shown}: ?ca={ca}: no such file (the caster's CA certificate, PEM)")
    user_text, has_pw, pw_text = userinfo.partition(":")
    user, password = unquote(user_text), unquote(pw_text)
    user, password, source = _password(user, password if has_pw else None, host, password_file, env, netrc_file, shown)
    return NtripUrl(host, port, mount, user, password, gga, int(version), scheme == "ntrips", ca, source)


def _password(user: str, in_url: str | None, host: str, password_file: Path | None, env: Mapping[str, str],
              netrc_file: Path | None, shown: str) -> tuple[str, str, str]:
    """(user, password, where it came from): the order of the module docstring."""
    if in_url is not None and password_file is not None:
        raise NtripUrlError(f"--ntrip {shown}: a password in the URL and --ntrip-password-file {password_file}: give it once "
                            "(the file keeps it out of ps and the unit file)")
    if in_url is not None:
        return user, in_url, "url"
    if password_file is not None:
        return user, read_password_file(password_file), "file"
    if env.get(PASSWORD_ENV):
        return user, env[PASSWORD_ENV], "env"
    path = netrc_file or (Path(env["NETRC"]) if env.get("NETRC") else Path.home() / ".netrc")
    if path.is_file():
        try:
            entry = netrc.netrc(str(path)).authenticators(host)
        except netrc.NetrcParseError as exc:
            # the exception's text may quote the line (a password): say only where
            raise NtripUrlError(f"{exc.filename or path}:{exc.lineno}: not a valid netrc line") from None
        except OSError as exc:
            raise NtripUrlError(f"{path}: cannot read: {exc.strerror}") from None
        if entry is not None:
            login, _, pw = entry
            if not user or user == login:
                return user or login, pw or "", "netrc"
    return user, "", ""


def read_password_file(path: Path) -> str:
    """The first line of ``path``, without its line end (the rest of the file is ignored)."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise NtripUrlError(f"--ntrip-password-file {path}: cannot read: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise NtripUrlError(f"--ntrip-password-file {path}: not UTF-8 text") from None
    line = text.splitlines()[0] if text else ""
    if not line:
        raise NtripUrlError(f"--ntrip-password-file {path}: the first line is empty (expected the password)")
    return line
