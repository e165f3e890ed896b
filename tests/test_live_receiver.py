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
    """Reads the pty master; answers each CFG-VALSET with ACK (or NAK for the keys in ``nak_keys``; silent if ``mute``).

    ``nak_saved_keys``: NAK those keys only when written to BBR or flash (a full or locked flash).
    ``state``: the receiver's layers as its ACKs left them: {"ram"|"bbr"|"flash": {key: value}}.
    """

    def __init__(self, nak_keys: tuple[str, ...] = (), mute: bool = False, nak_saved_keys: tuple[str, ...] = ()):
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        self.path = os.ttyname(self.slave)
        self.nak_keys, self.mute, self.nak_saved_keys = nak_keys, mute, nak_saved_keys
        self.state: dict[str, dict[str, int]] = {"ram": {}, "bbr": {}, "flash": {}}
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
                nak |= (msg.bbr or msg.flash) and any(hasattr(msg, k) for k in self.nak_saved_keys)
                if not nak:  # a NAKed CFG-VALSET changes nothing (u-blox: each message is applied whole or not)
                    for layer in self.state:
                        if getattr(msg, layer):
                            self.state[layer].update({k: getattr(msg, k) for k in msg.__dict__ if k.startswith("CFG_")})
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
    assert result.saved == result.acked and result.save_layers == ("flash",)
    # every group ACKed in RAM first, then the same groups saved (flash only: bbr not asked)
    assert [(m.ram, m.bbr, m.flash) for m in rx.valsets] == [(1, 0, 0)] * 4 + [(0, 0, 1)] * 4
    assert all(m.identity == "CFG-VALSET" for m in rx.valsets)
    assert rx.state["ram"] == rx.state["flash"] and rx.state["bbr"] == {}
    got = rx.state["ram"]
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
    assert "refused (UBX-ACK-NAK) the nmea settings in RAM" in err and "CFG_NMEA_HIGHPREC=1" in err, err
    assert "in RAM: rate; not applied: nmea" in err, err
    assert rx.valsets[0].CFG_RATE_MEAS == 200 and len(rx.valsets) == 2  # stopped at the refusal


def test_no_answer_and_bad_arguments():
    rx = FakeUblox(mute=True)
    try:
        with pytest.raises(ReceiverConfigError, match="no UBX-ACK for the rate settings in RAM within 0.3 s"):
            configure(rx.path, plan(10), timeout_s=0.3)
    finally:
        rx.close()
    with pytest.raises(ReceiverConfigError, match="must be above 0 and at most 25 Hz"):
        plan(50)
    with pytest.raises(ReceiverConfigError, match="one of usb"):
        plan(10, "can0")
    r = subprocess.run(RTKDR + ["receiver", "configure", "--port", "/dev/rtkdr-no-such-port"], capture_output=True, timeout=60)
    assert r.returncode == 2 and b"cannot open /dev/rtkdr-no-such-port" in r.stderr and b"Traceback" not in r.stderr


def test_a_refusal_in_ram_saves_nothing_and_says_what_was_applied():
    """Issue 28 point 7: the second message refused; before, the first (rate) was already saved to flash, unsaid."""
    from typer.testing import CliRunner

    from rtkdr.cli.main import app

    rx = FakeUblox(nak_keys=("CFG_NMEA_HIGHPREC",))
    try:
        r = CliRunner().invoke(app, ["receiver", "configure", "--port", rx.path, "--rate", "5", "--ubx", "--save"])
    finally:
        rx.close()
    err = " ".join(r.output.split())
    assert r.exit_code == 1 and isinstance(r.exception, SystemExit), err
    assert rx.state["flash"] == {} and rx.state["bbr"] == {}  # nothing saved
    assert rx.state["ram"] == {"CFG_RATE_MEAS": 200, "CFG_RATE_NAV": 1}
    assert [(m.ram, m.bbr, m.flash) for m in rx.valsets] == [(1, 0, 0)] * 2  # ubx never sent
    assert ("in RAM: rate; saved to bbr and flash: nothing; not saved (RAM only, lost at power off): rate;"
            " not applied: nmea, ubx") in err, err


def test_a_refusal_while_saving_says_what_is_saved_and_what_is_only_in_ram():
    rx = FakeUblox(nak_saved_keys=("CFG_MSGOUT_UBX_NAV_PVT_USB",))
    try:
        with pytest.raises(ReceiverConfigError) as failed:
            configure(rx.path, plan(10, ubx=True), layers=LAYERS["ram"] | LAYERS["bbr"] | LAYERS["flash"], timeout_s=1.0)
    finally:
        rx.close()
    res = failed.value.result
    assert res.acked == ("rate", "nmea", "ubx") and res.saved == ("rate", "nmea") and not res.not_sent
    assert "refused (UBX-ACK-NAK) the ubx settings in bbr and flash" in str(failed.value)
    assert "in RAM: rate, nmea, ubx; saved to bbr and flash: rate, nmea; not saved (RAM only, lost at power off): ubx" in str(failed.value)
    assert "CFG_MSGOUT_UBX_NAV_PVT_USB" in rx.state["ram"] and "CFG_MSGOUT_UBX_NAV_PVT_USB" not in rx.state["flash"]
    assert rx.state["flash"]["CFG_RATE_MEAS"] == 100


@pytest.mark.parametrize("args", [["--rate", "0"], ["--interface", "can"]])
def test_options_to_fix_exit_2(args):
    """An option to fix is exit 2 (README, exit codes), one line naming it, before the device is opened; a
    receiver that refuses is 1 (above). They were 1 (new-user trial of issue 28)."""
    from typer.testing import CliRunner

    from rtkdr.cli.main import app

    r = CliRunner().invoke(app, ["receiver", "configure", "--port", "/dev/rtkdr-no-such-port", *args])
    assert r.exit_code == 2, r.output
    assert args[0] in r.output and "cannot open" not in r.output and "Traceback" not in r.output
