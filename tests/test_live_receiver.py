"""``rtkdr receiver configure`` against a u-blox stand-in on a pty that answers ACK, NAK or nothing.

The stand-in parses every CFG-VALSET with pyubx2 (so the bytes are what a
real receiver would decode), records the keys, streams NMEA noise around its
answers as a running receiver does, and answers UBX-ACK-ACK or UBX-ACK-NAK.
"""

from __future__ import annotations

import os
import select
import subprocess
import sys
import threading
import tty

from pyubx2 import SET, UBXMessage, UBXReader

from rtkdr.live.feed import fix_sentences
from rtkdr.live.ubx_config import LAYERS, ReceiverConfigError, configure, plan
from rtkdr.core.types import GnssFix

import pytest

RTKDR = [sys.executable, "-m", "rtkdr.cli.main"]
NOISE = fix_sentences(GnssFix(1.7e9, 37.7, -122.4, 10.0, 1))


class FakeUblox:
    """Reads the pty master; answers each CFG-VALSET with ACK (or NAK for the keys in ``nak_keys``; silent if ``mute``)."""

    def __init__(self, nak_keys: tuple[str, ...] = (), mute: bool = False):
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        self.path = os.ttyname(self.slave)
        self.nak_keys, self.mute = nak_keys, mute
        self.valsets: list = []
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run)
        self._t.start()

    def _run(self) -> None:
        buf = bytearray()
        while not self._stop.is_set():
            r, _, _ = select.select([self.master], [], [], 0.02)
            if not r:
                continue
            buf += os.read(self.master, 4096)
            while len(buf) >= 8 and buf[:2] == b"\xb5\x62" and len(buf) >= 8 + (buf[4] | buf[5] << 8):
                n = 8 + (buf[4] | buf[5] << 8)
                msg = UBXReader.parse(bytes(buf[:n]), msgmode=SET)
                del buf[:n]
                self.valsets.append(msg)
                if self.mute:
                    continue
                nak = any(hasattr(msg, k) for k in self.nak_keys)
                ack = UBXMessage("ACK", "ACK-NAK" if nak else "ACK-ACK", 0, clsID=0x06, msgID=0x8A).serialize()
                os.write(self.master, NOISE + ack[:3] + ack[3:] + NOISE)  # an answer amid NMEA traffic

    def close(self) -> None:
        self._stop.set()
        self._t.join(5)
        os.close(self.master)
        os.close(self.slave)


def test_configure_sends_the_plan_and_checks_every_ack():
    rx = FakeUblox()
    try:
        os.write(rx.master, NOISE * 3)  # already talking before we start: flushed, not mistaken for an answer
        result = configure(f"serial://{rx.path}", plan(10, "usb", ubx=True, esf_meas_off=True), layers=LAYERS["ram"] | LAYERS["flash"])
    finally:
        rx.close()
    assert result.acked == ("rate", "nmea", "ubx", "esf-meas-off") and result.items == 9
    got = {}
    for m in rx.valsets:
        assert m.identity == "CFG-VALSET" and m.ram == 1 and m.flash == 1 and m.bbr == 0
        got.update({k: getattr(m, k) for k in m.__dict__ if k.startswith("CFG_")})
    assert got == {"CFG_RATE_MEAS": 100, "CFG_RATE_NAV": 1, "CFG_MSGOUT_NMEA_ID_GGA_USB": 1, "CFG_MSGOUT_NMEA_ID_RMC_USB": 1,
                   "CFG_MSGOUT_NMEA_ID_GST_USB": 1, "CFG_NMEA_HIGHPREC": 1, "CFG_MSGOUT_UBX_NAV_PVT_USB": 1,
                   "CFG_MSGOUT_UBX_NAV_HPPOSLLH_USB": 1, "CFG_MSGOUT_UBX_ESF_MEAS_USB": 0}


def test_nak_is_a_clear_error_from_the_cli():
    rx = FakeUblox(nak_keys=("CFG_NMEA_HIGHPREC",))
    try:
        r = subprocess.run(RTKDR + ["receiver", "configure", "--port", rx.path, "--rate", "5", "--interface", "uart1"],
                           capture_output=True, timeout=60)
    finally:
        rx.close()
    err = r.stderr.decode()
    assert r.returncode == 1 and "Traceback" not in err
    assert "refused (UBX-ACK-NAK) the nmea settings" in err and "CFG_NMEA_HIGHPREC=1" in err, err
    assert rx.valsets[0].CFG_RATE_MEAS == 200 and len(rx.valsets) == 2  # stopped at the refusal


def test_no_answer_and_bad_arguments():
    rx = FakeUblox(mute=True)
    try:
        with pytest.raises(ReceiverConfigError, match="no UBX-ACK for the rate settings within 0.3 s"):
            configure(rx.path, plan(10), timeout_s=0.3)
    finally:
        rx.close()
    with pytest.raises(ReceiverConfigError, match="between 0 and 25 Hz"):
        plan(50)
    with pytest.raises(ReceiverConfigError, match="one of usb"):
        plan(10, "can0")
    r = subprocess.run(RTKDR + ["receiver", "configure", "--port", "/dev/rtkdr-no-such-port"], capture_output=True, timeout=60)
    assert r.returncode == 1 and b"cannot open /dev/rtkdr-no-such-port" in r.stderr and b"Traceback" not in r.stderr
