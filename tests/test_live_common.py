"""Shared fixtures of the live tests: a pty receiver, a virtual CAN bus, an NMEA client (no tests here).

Only loopback, ptys and python-can's virtual bus are used; every helper is a
context manager that closes its fds/sockets/buses and joins its threads.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import socket
import threading
import tomllib
import tty
import uuid
from pathlib import Path

import can

from rtkdr.io.readers.canmap import CanMap, parse_can_map
from rtkdr.live.feed import RawFrame

DATA = Path(__file__).resolve().parents[1] / "src" / "rtkdr" / "data" / "comma2k19-rav4-highway"


class PtyReceiver:
    """A GNSS receiver on a pty: the loop opens ``link`` (a symlink to the slave), the test writes the master.

    ``unplug()`` closes the pty (reads on the slave fail like an unplugged USB
    receiver); ``plug()`` makes a new pty and re-points the symlink, as udev
    re-creates /dev/serial/by-id/... when the receiver comes back.
    """

    def __init__(self, folder: Path):
        self.link = Path(folder) / "gnss-tty"
        self.master: int | None = None
        self.slave: int | None = None
        self.plug()

    def plug(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)  # no echo / line editing before pyserial configures the port
        self.master, self.slave = master, slave
        tmp = self.link.with_suffix(".new")
        if tmp.is_symlink():
            tmp.unlink()
        os.symlink(os.ttyname(slave), tmp)
        os.replace(tmp, self.link)

    def unplug(self) -> None:
        for fd in (self.master, self.slave):
            if fd is not None:
                os.close(fd)
        self.master = self.slave = None
        if self.link.is_symlink():
            self.link.unlink()

    def write(self, data: bytes) -> None:
        assert self.master is not None
        view = memoryview(data)
        while view:
            n = os.write(self.master, view)
            view = view[n:]

    def __enter__(self) -> "PtyReceiver":
        return self

    def __exit__(self, *exc) -> None:
        self.unplug()


class VirtualCan:
    """The car's bus (``channel``) with a sender that keeps the log's timestamps, and an output bus name."""

    def __init__(self):
        tag = uuid.uuid4().hex[:8]
        self.channel = f"rtkdr-test-car-{tag}"
        self.out_channel = f"rtkdr-test-out-{tag}"
        self.bus = can.Bus(interface="virtual", channel=self.channel, preserve_timestamps=True)

    def send(self, f: RawFrame) -> None:
        self.bus.send(can.Message(timestamp=f.t_s, arbitration_id=f.frame_id, is_extended_id=f.is_extended, data=f.data))

    def send_raw(self, t_s: float, frame_id: int, data: bytes) -> None:
        self.bus.send(can.Message(timestamp=t_s, arbitration_id=frame_id, is_extended_id=False, data=data))

    def __enter__(self) -> "VirtualCan":
        return self

    def __exit__(self, *exc) -> None:
        self.bus.shutdown()


class _Collector:
    def __init__(self, channel: str):
        self.bus = can.Bus(interface="virtual", channel=channel)
        self._msgs: list[can.Message] = []

    def messages(self) -> list[can.Message]:
        while True:
            m = self.bus.recv(timeout=0)
            if m is None:
                return self._msgs
            self._msgs.append(m)


@contextlib.contextmanager
def collect_can_outputs(channel: str):
    """A listener on the output bus, created before the loop sends anything."""
    c = _Collector(channel)
    try:
        yield c
    finally:
        c.messages()
        c.bus.shutdown()


class NmeaClient:
    """Connects to the loop's NMEA server and reads until the server closes."""

    def __init__(self, port: int):
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=5)
        self._buf = bytearray()
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._read, daemon=False)
        self._thread.start()

    def _read(self) -> None:
        while True:
            try:
                chunk = self.sock.recv(65536)
            except (socket.timeout, OSError):
                return
            if not chunk:
                return
            with self._lock:
                self._buf += chunk

    @property
    def data(self) -> bytes:
        with self._lock:
            return bytes(self._buf)

    def __enter__(self) -> "NmeaClient":
        return self

    def __exit__(self, *exc) -> None:
        self._thread.join(10)
        self.sock.close()
        assert not self._thread.is_alive()


def reference_folder(folder: Path, nmea: bytes) -> Path:
    """A drive folder holding exactly what the live test sends: the NMEA bytes and comma2k19's CAN log."""
    folder.mkdir(parents=True)
    (folder / "gnss.nmea").write_bytes(nmea)
    os.symlink(DATA / "can.log", folder / "can.log")
    shutil.copyfile(DATA / "toyota_new_mc_pt_generated.dbc", folder / "toyota_new_mc_pt_generated.dbc")
    shutil.copyfile(DATA / "drive.toml", folder / "drive.toml")
    return folder


def can_map_for(folder: Path) -> CanMap:
    table = tomllib.loads((folder / "drive.toml").read_text())["can"]
    return parse_can_map(table, folder, source=folder / "drive.toml")


# ---------------------------------------------------------------- the bundled drive as live inputs (fault tests)
WAIT_S = 10.0


def drive_inputs():
    """The bundled drive's fixes and its wheel/yaw CAN frames (ids 0x24, 0xAA), for the live fault tests."""
    from rtkdr.io.drive import load_drive
    from rtkdr.live.feed import candump_frames

    d = load_drive(DATA)
    frames = [f for f in candump_frames(DATA / "can.log", channel="can0") if f.frame_id in (0x24, 0xAA)]
    return d.gnss, frames


def drive_window(inputs, t0: float, t1: float):
    """The fixes and frames with t0 <= t_s < t1."""
    fixes, frames = inputs
    return [g for g in fixes if t0 <= g.t_s < t1], [f for f in frames if t0 <= f.t_s < t1]


def live_config(**kw):
    """A LiveConfig for the bundled drive's CAN map with fast reconnects and a 0.5 s silence timeout."""
    from rtkdr.live import LiveConfig

    base = dict(can_map=can_map_for(DATA), reconnect_min_s=0.01, reconnect_max_s=0.05, silence_timeout_s=0.5)
    base.update(kw)
    return LiveConfig(**base)


def wait_for(loop, pred, what: str) -> None:
    assert loop.wait_until(pred, WAIT_S), f"timed out waiting for {what}: {loop.status()}"
