"""``--gpsd-control /run/gpsd.sock``: rtkdr tells gpsd to read its ``--nmea-out``, at start and whenever gpsd lost it.

gpsd (3.22 measured) frees a ``tcp://`` device it cannot open at its start
("device activation failed, freeing device": rtkdr takes 0.5-2 s to listen)
and does not reconnect by itself to one that went away (an rtkdr restart
under ``Restart=always``; no reconnect within 3 s): no position reaches gpsd
until gpsd is restarted. Its control socket (``gpsd -F PATH``; Debian's
``gpsd.socket`` opens ``/run/gpsd.sock``) takes ``+DEVICE\n``: ``OK`` when
it adds the device, ``ERROR`` when it has it already. A ``-n`` device that
closed is reopened by gpsd ~2-3 s later, but only when something wakes
gpsd's loop: with nothing to wake it, never (measured, 3.22: no reconnect in
12 s); a control command does. So :class:`GpsdAnnouncer` sends ``+`` once
rtkdr listens, then every ``every_s`` (0.5 s: gpsd is back on an rtkdr
restart 3.0 s after the old one went away with ``+`` every second, 5.0 s
with every 5 s, measured): ``OK`` after the first means gpsd had lost the
device (gpsd restarted) and has it back (counted in ``readds``).

Sometimes (5 restarts in 18, measured) gpsd misses the end of the old
connection: it answers "already active" to every ``+`` and never reads
the new rtkdr. So when gpsd has not connected to rtkdr's NMEA server
(``accepted()``, its count of accepted clients) ``stall_s`` after the first
``+`` and gpsd says it has the device, the announcer sends ``-DEVICE`` then
``+DEVICE``: gpsd closes the stale connection and opens a new one at once
(``recoveries`` counts them). That is the only remove: gpsd with no device
and no client left shuts itself down ("no subscribers or devices, shutting
down", measured), which a socket-activated gpsd (Debian's ``gpsd.socket``)
survives (the next ``+`` starts it again) and a stuck one did not serve
anyway; a remove at rtkdr's stop would take down a healthy gpsd, so there is none.

A control socket that cannot be reached (gpsd not up yet, no permission) is
said in ``last_error`` and retried at the same interval; never fatal.
"""

from __future__ import annotations

import socket
import threading
import time
from pathlib import Path
from typing import Callable

CONTROL_TIMEOUT_S = 2.0


class GpsdControlError(OSError):
    """gpsd's control socket could not be reached or did not answer."""


def gpsd_command(path: str | Path, command: str, timeout_s: float = CONTROL_TIMEOUT_S) -> str:
    """Send one control command (``+tcp://...``); gpsd's answer, ``OK`` or ``ERROR``."""
    try:
        with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
            s.settimeout(timeout_s)
            s.connect(str(path))
            s.sendall(command.encode("ascii") + b"\n")
            answer = b""
            while not answer.endswith(b"\n"):
                chunk = s.recv(64)
                if not chunk:
                    break
                answer += chunk
    except OSError as exc:
        raise GpsdControlError(f"control socket {path}: {exc.strerror or exc}") from None
    text = answer.decode("ascii", "replace").strip()
    if text not in ("OK", "ERROR"):
        raise GpsdControlError(f"control socket {path}: unexpected answer {text[:40]!r} (is it gpsd -F?)")
    return text


def device_url(host: str, port: int) -> str:
    """The ``tcp://`` device gpsd opens for an NMEA server bound to ``host`` (any address: loopback)."""
    if host in ("0.0.0.0", "", "::"):
        host = "127.0.0.1"
    return f"tcp://[{host}]:{port}" if ":" in host else f"tcp://{host}:{port}"


class GpsdAnnouncer:
    """Keeps gpsd reading ``device`` through its control socket ``path`` (see the module docstring).

    ``announce()`` is the first, synchronous ``+`` (its answer for the CLI to
    print); ``start()`` the periodic thread; ``stop()`` ends it. Counters:
    ``adds`` (``OK`` answers), ``readds`` (``OK`` after an earlier answer: gpsd had lost the device),
    ``recoveries`` (removes and adds of a device gpsd claimed but did not read).
    ``accepted``: the NMEA server's count of accepted clients (None: no recovery).
    """

    def __init__(self, path: str | Path, device: str, every_s: float = 0.5,
                 accepted: Callable[[], int] | None = None, stall_s: float = 3.0):
        self.path = str(path)
        self.device = device
        self.every_s = every_s
        self.accepted = accepted
        self.stall_s = stall_s
        self.recoveries = 0
        self._seen = accepted() if accepted is not None else 0
        self._since = time.monotonic()
        self.adds = 0
        self.readds = 0
        self.answers = 0  # answers gpsd gave (OK or ERROR)
        self.last_error = ""
        self.last_answer = ""
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="rtkdr-gpsd-control", daemon=True)

    def _add(self) -> str:
        try:
            answer = gpsd_command(self.path, "+" + self.device)
        except GpsdControlError as exc:
            self.last_error = str(exc)
            return ""
        self.last_error = ""
        self.last_answer = answer
        if answer == "OK":
            self.adds += 1
            if self.answers:
                self.readds += 1  # gpsd had lost it (restarted) and took it again
        self.answers += 1
        return answer

    def announce(self) -> str:
        """The first ``+``: ``OK`` (added), ``ERROR`` (gpsd had it: woken, it reopens it), "" (not reached: ``last_error``)."""
        return self._add()

    def start(self) -> None:
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(self.every_s):
            answer = self._add()
            if self.accepted is None:
                continue
            if self.accepted() > self._seen:  # gpsd (or another client) came: nothing to recover
                self._seen, self._since = self.accepted(), time.monotonic()
                self.accepted = None
            elif answer == "ERROR" and time.monotonic() - self._since > self.stall_s:
                self._recover()

    def _recover(self) -> None:
        """gpsd claims the device but does not read it: remove and add it again (see the module docstring)."""
        self._since = time.monotonic()
        self.recoveries += 1
        try:
            gpsd_command(self.path, "-" + self.device)
        except GpsdControlError as exc:
            self.last_error = str(exc)
            return
        self._add()

    def stop(self) -> None:
        """End the periodic thread (the device stays in gpsd: see the module docstring)."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(CONTROL_TIMEOUT_S + 1)
