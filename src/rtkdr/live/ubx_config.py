"""u-blox receiver set-up for ``rtkdr live``: CFG-VALSET (pyubx2), each one checked for its UBX-ACK.

``rtkdr receiver configure --port serial:///dev/ttyACM0 --rate 10`` (see
:func:`plan` for what is set) writes the items as one CFG-VALSET per group
and waits for ``UBX-ACK-ACK`` of ``CFG-VALSET``; a ``UBX-ACK-NAK`` (the
receiver refused: an unknown key on an older firmware, a rate it cannot do)
or no answer within ``timeout_s`` is a :class:`ReceiverConfigError` that says
which group and keys. NMEA and other UBX traffic interleaved with the answer
are skipped. Works on u-blox generation 9+ (F9P, F9R, M9N: the
configuration interface with keys); an M8 needs the legacy CFG-MSG/CFG-RATE.

Transactional: every group goes to RAM first (the running configuration)
and must be acknowledged there; only when all are, the same groups are
written to the saved layers (BBR and/or flash) asked for. So a refusal never
leaves a half plan saved to flash: the error's :class:`ConfigResult`
(``ReceiverConfigError.result``) and its message say which groups are in
RAM, which were saved, which was refused and which were not sent.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

ACK_CLASS, ACK_ACK, ACK_NAK = 0x05, 0x01, 0x00
CFG_CLASS, CFG_VALSET = 0x06, 0x8A
INTERFACES = ("usb", "uart1", "uart2", "i2c", "spi")
LAYERS = {"ram": 1, "bbr": 2, "flash": 4}
MAX_RATE_HZ = 25.0


class ReceiverConfigError(RuntimeError):
    """The receiver refused a setting (NAK), did not answer, or the port cannot be used.

    ``result``: what was applied before the failure (None when nothing was sent).
    """

    def __init__(self, message: str, result: "ConfigResult | None" = None):
        super().__init__(message)
        self.result = result


@dataclass(frozen=True)
class ConfigGroup:
    """One CFG-VALSET: a name for messages and the (key, value) items."""

    name: str
    items: tuple[tuple[str, int], ...]


@dataclass(frozen=True)
class ConfigResult:
    """What the receiver holds after :func:`configure` (complete, or up to a refusal).

    ``acked``: groups acknowledged in RAM (running). ``saved``: groups also
    acknowledged in the saved layers (BBR/flash). ``refused``: the group that
    failed ("" if none), ``not_sent``: groups never sent because of it.
    """

    acked: tuple[str, ...]  # group names the receiver acknowledged in RAM
    items: int  # keys set in RAM
    skipped_bytes: int = 0  # NMEA/other traffic read past while waiting for the answers
    log: tuple[str, ...] = field(default_factory=tuple)
    saved: tuple[str, ...] = ()
    refused: str = ""
    not_sent: tuple[str, ...] = ()
    save_layers: tuple[str, ...] = ()  # the saved layers asked for ("bbr", "flash"); () = RAM only

    def applied(self) -> str:
        """One sentence: what is in RAM, what is saved, what is not."""
        ram = ", ".join(self.acked) or "nothing"
        text = f"in RAM: {ram}"
        if self.save_layers:
            where = " and ".join(self.save_layers)
            text += f"; saved to {where}: {', '.join(self.saved) or 'nothing'}"
            unsaved = [g for g in self.acked if g not in self.saved]
            if unsaved:
                text += f"; not saved (RAM only, lost at power off): {', '.join(unsaved)}"
        missing = ([self.refused] if self.refused else []) + list(self.not_sent)
        if missing:
            text += f"; not applied: {', '.join(missing)}"
        return text


def plan(rate_hz: float, interface: str = "usb", ubx: bool = False, esf_meas_off: bool = False,
         high_precision_nmea: bool = True) -> list[ConfigGroup]:
    """The CFG-VALSET groups for rtkdr: measurement rate, GGA/RMC/GST on, high-precision NMEA, optional UBX.

    rate_hz: navigation rate (1..25 Hz; CFG-RATE-MEAS = 1000/rate ms, nav rate 1).
    ubx: also NAV-PVT + NAV-HPPOSLLH (rtkdr reads both; HPPOSLLH gives mm positions).
    esf_meas_off: stop UBX-ESF-MEAS (F9R: the wheel ticks/IMU echo is not needed when CAN gives them).
    """
    if interface not in INTERFACES:
        raise ReceiverConfigError(f"--interface {interface!r}: one of {', '.join(INTERFACES)}")
    if not (0 < rate_hz <= MAX_RATE_HZ):
        raise ReceiverConfigError(f"--rate {rate_hz:g}: must be above 0 and at most {MAX_RATE_HZ:g} Hz")
    meas_ms = round(1000.0 / rate_hz)
    port = interface.upper()
    groups = [ConfigGroup("rate", (("CFG_RATE_MEAS", meas_ms), ("CFG_RATE_NAV", 1)))]
    nmea = [(f"CFG_MSGOUT_NMEA_ID_{m}_{port}", 1) for m in ("GGA", "RMC", "GST")]
    if high_precision_nmea:
        nmea.append(("CFG_NMEA_HIGHPREC", 1))  # 7 decimals of minutes (0.2 mm) instead of 5 (2 cm)
    groups.append(ConfigGroup("nmea", tuple(nmea)))
    if ubx:
        groups.append(ConfigGroup("ubx", ((f"CFG_MSGOUT_UBX_NAV_PVT_{port}", 1), (f"CFG_MSGOUT_UBX_NAV_HPPOSLLH_{port}", 1))))
    if esf_meas_off:
        groups.append(ConfigGroup("esf-meas-off", ((f"CFG_MSGOUT_UBX_ESF_MEAS_{port}", 0),)))
    return groups


def valset_bytes(group: ConfigGroup, layers: int) -> bytes:
    from pyubx2 import UBXMessage

    return UBXMessage.config_set(layers, 0, list(group.items)).serialize()


def _read_answer(port, timeout_s: float) -> tuple[str, int]:
    """Read until an ACK/NAK of CFG-VALSET: ('ack' | 'nak' | 'timeout', bytes skipped)."""
    from rtkdr.io.readers.framing import Framer, UbxFrame

    framer = Framer(kinds=("ubx",))  # NMEA text and false syncs between the frames are skipped bytes
    skipped = 0
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        chunk = port.read(max(1, min(port.in_waiting, 4096)))
        for frame in framer.feed(chunk) if chunk else ():
            if not isinstance(frame, UbxFrame):
                skipped += len(frame.data)
                continue
            raw = frame.raw
            if raw[2] == ACK_CLASS and len(frame.payload) >= 2 and raw[6] == CFG_CLASS and raw[7] == CFG_VALSET:
                if raw[3] == ACK_ACK:
                    return "ack", skipped
                if raw[3] == ACK_NAK:
                    return "nak", skipped
            skipped += len(raw)
    return "timeout", skipped


def _layer_names(layers: int) -> tuple[str, ...]:
    return tuple(name for name, bit in LAYERS.items() if layers & bit)


def configure(port_url: str, groups: list[ConfigGroup], layers: int = LAYERS["ram"], baud: int = 115200,
              timeout_s: float = 2.0) -> ConfigResult:
    """Send each group as a CFG-VALSET on ``port_url`` (pyserial URL or device path) and check its ACK.

    ``layers``: bit mask of :data:`LAYERS`. RAM is always written first, every
    group ACKed there, then the saved layers of ``layers`` (BBR, flash) in a
    second pass (see the module docstring).
    """
    import serial

    path = port_url[len("serial://"):] if port_url.startswith("serial://") else port_url
    try:
        port = serial.serial_for_url(path, baudrate=baud, timeout=0.05)
    except (serial.SerialException, OSError, ValueError) as exc:
        raise ReceiverConfigError(f"cannot open {path}: {exc}") from None
    save = layers & (LAYERS["bbr"] | LAYERS["flash"])
    save_names = _layer_names(save)
    acked: list[str] = []
    saved: list[str] = []
    log: list[str] = []
    skipped = 0

    def result(refused: str = "", not_sent: tuple[str, ...] = ()) -> ConfigResult:
        items = sum(len(g.items) for g in groups if g.name in acked)
        return ConfigResult(tuple(acked), items, skipped, tuple(log), tuple(saved), refused, not_sent, save_names)

    passes = [(LAYERS["ram"], "RAM", acked)] + ([(save, " and ".join(save_names), saved)] if save else [])
    try:
        port.reset_input_buffer()
        for n_pass, (layer_bits, where, done) in enumerate(passes):
            for k, g in enumerate(groups):
                port.write(valset_bytes(g, layer_bits))
                port.flush()
                answer, n = _read_answer(port, timeout_s)
                skipped += n
                keys = ", ".join(f"{key}={v}" for key, v in g.items)
                if answer != "ack":
                    # the first pass: the rest was never sent; the save pass: the rest is in RAM but not saved
                    rest = tuple(x.name for x in groups[k + 1:])
                    partial = result(g.name, rest) if n_pass == 0 else result()
                    why = (f"the receiver refused (UBX-ACK-NAK) the {g.name} settings in {where}: {keys}"
                           f" (not a u-blox generation 9+ receiver, or a value it does not support)" if answer == "nak"
                           else f"no UBX-ACK for the {g.name} settings in {where} within {timeout_s:g} s on {path}"
                                f" (wrong port or baud rate, or not a u-blox receiver): {keys}")
                    raise ReceiverConfigError(f"{why}. {partial.applied()}", partial)
                done.append(g.name)
                log.append(f"{g.name}: {keys} -> ACK ({where})")
    except (serial.SerialException, OSError) as exc:
        raise ReceiverConfigError(f"{path}: {exc}. {result().applied()}", result()) from None
    finally:
        port.close()
    return result()
