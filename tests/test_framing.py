"""The shared push framer (io/readers/framing.py): known answers on a real receiver capture, every chunking, junk and bad checksums counted."""

from __future__ import annotations

import datetime as dt
import io
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from pynmeagps import GET as NMEA_GET
from pynmeagps import NMEAMessage
from pyrtcm import calc_crc24q
from pyubx2 import GET, SET, UBX_PROTOCOL, UBXMessage, UBXReader

from rtkdr.io.readers.framing import (
    JUNK_LINE,
    NON_NMEA,
    TRUNCATED_SENTENCE,
    BadFrame,
    Framer,
    Garbage,
    RtcmFrame,
    TextLine,
    Truncated,
    UbxFrame,
    crc24q,
    scan_nmea_line,
    ubx_checksum,
)
from rtkdr.live.caster import synthetic_rtcm
from rtkdr.live.ntrip import message_number

FIXTURES = Path(__file__).parent / "fixtures" / "nmea"
# tests/fixtures/nmea/README.md: valid sentences per file (an independent per-line scan)
NOFIX_SENTENCES = {"GAGSV": 45, "GBGSV": 38, "GLGSV": 49, "GNGGA": 81, "GNGLL": 32, "GNGSA": 247,
                   "GNRMC": 90, "GNTXT": 102, "GNVTG": 83, "GPGSV": 51}
MIXED2_SENTENCES = {"GAGSV": 1, "GBGSV": 1, "GLGSV": 3, "GNDTM": 1, "GNGBS": 1, "GNGGA": 1, "GNGLL": 1, "GNGNS": 1,
                    "GNGRS": 4, "GNGSA": 4, "GNGST": 1, "GNRMC": 1, "GNVLW": 1, "GNVTG": 1, "GNZDA": 1, "GPGSV": 2, "PUBX": 3}


def _frame_all(data: bytes, cuts: list[int] | None = None, **kw) -> tuple[list, Framer]:
    f = Framer(**kw)
    out: list = []
    bounds = [0, *(cuts or []), len(data)]
    for a, b in zip(bounds, bounds[1:]):
        out += f.feed(data[a:b])
    return out + f.finish(), f


def _bytes_of(frame) -> bytes:
    return frame.raw if isinstance(frame, (UbxFrame, RtcmFrame)) else frame.data


def _sentences(frames) -> Counter:
    return Counter(s.address.decode() for fr in frames if isinstance(fr, TextLine) for s in fr.nmea.sentences if s.ok)


def _assert_every_byte_once(frames, data: bytes) -> None:
    pos = 0
    for fr in frames:
        assert fr.offset == pos, fr
        pos += len(_bytes_of(fr))
    assert b"".join(_bytes_of(fr) for fr in frames) == data


def test_real_receiver_capture_known_answers():
    """u-blox M9 serial capture (pyubx2's example): 160 UBX frames and 818 NMEA sentences, every byte in one frame."""
    data = (FIXTURES / "ublox_nofix_mixed.ubx").read_bytes()
    frames, f = _frame_all(data)
    _assert_every_byte_once(frames, data)
    keys = Counter(fr.key for fr in frames if isinstance(fr, UbxFrame))
    assert keys == {(0x06, 0x8B): 70, (0x05, 0x01): 56, (0x06, 0x8A): 27, (0x05, 0x00): 7}
    # pyubx2's own framer agrees on the frames it knows in GET mode (CFG-VALSET is a SET message to it) ...
    theirs = Counter((raw[2], raw[3]) for raw, _ in UBXReader(io.BytesIO(data), protfilter=UBX_PROTOCOL, quitonerror=0))
    assert theirs == {k: n for k, n in keys.items() if k != (0x06, 0x8A)}
    # ... and parses every one of ours, the CFG-VALSETs as SET messages
    for fr in frames:
        if isinstance(fr, UbxFrame):
            UBXReader.parse(fr.raw, msgmode=SET if fr.key == (0x06, 0x8A) else GET)
    assert _sentences(frames) == NOFIX_SENTENCES
    assert f.counts == {"ubx frames": 160, "text lines": 818}
    assert not any(isinstance(fr, (BadFrame, Garbage, Truncated)) for fr in frames)


def test_the_f9p_mixed_log_sentences_match_the_fixture_table():
    frames, f = _frame_all((FIXTURES / "ublox_f9p_mixed2.log").read_bytes())
    assert _sentences(frames) == MIXED2_SENTENCES
    assert f.counts["ubx frames"] == 26


@pytest.mark.parametrize("name", ["ublox_mixed_ubx_nmea.log", "ublox_f9p_mixed2.log"])
def test_a_split_at_every_byte_gives_the_same_frames(name):
    data = (FIXTURES / name).read_bytes()
    whole, _ = _frame_all(data)
    for k in range(1, len(data)):
        assert _frame_all(data, [k])[0] == whole, f"split at byte {k}"
    assert _frame_all(data, list(range(1, len(data))))[0] == whole  # one byte at a time


def _ack(msg_id: int) -> bytes:
    return UBXMessage("ACK", "ACK-ACK", GET, clsID=0x06, msgID=msg_id).serialize()


def _gga() -> bytes:
    return NMEAMessage("GP", "GGA", NMEA_GET, time=dt.time(10, 36, 7), lat=37.5, lon=-122.0, quality=1).serialize()


def test_garbage_between_frames_is_counted_to_the_byte():
    rtcm = synthetic_rtcm(2, seed=5)
    junk1, junk2 = b"\x00\x01junk\xff", b"\x13\x37" * 20
    data = junk1 + _ack(0x8A) + junk2 + rtcm[0] + _ack(0x8B) + rtcm[1] + b"\x42"
    frames, f = _frame_all(data, kinds=("ubx", "rtcm3"))
    _assert_every_byte_once(frames, data)
    assert [type(fr).__name__ for fr in frames] == ["Garbage", "UbxFrame", "Garbage", "RtcmFrame", "UbxFrame", "RtcmFrame", "Garbage"]
    assert f.counts["garbage bytes"] == len(junk1) + len(junk2) + 1
    assert f.counts["ubx frames"] == 2 and f.counts["rtcm3 frames"] == 2
    got = [fr for fr in frames if isinstance(fr, RtcmFrame)]
    assert [g.raw for g in got] == rtcm[:2] and [g.number for g in got] == [message_number(r) for r in rtcm[:2]]
    assert [g.payload for g in got] == [r[3:-3] for r in rtcm[:2]]
    # without lines garbage is handed out as it comes (in pieces), the frames and the byte count do not change
    for k in range(1, len(data)):
        split, fk = _frame_all(data, [k], kinds=("ubx", "rtcm3"))
        _assert_every_byte_once(split, data)
        assert [fr for fr in split if not isinstance(fr, Garbage)] == [fr for fr in frames if not isinstance(fr, Garbage)]
        assert fk.counts["garbage bytes"] == f.counts["garbage bytes"], k


def test_bad_checksums_are_counted_and_the_stream_resynchronises():
    good, bad = _ack(0x8A), bytearray(_ack(0x8B))
    bad[7] ^= 0x01  # msgID inside the payload: the Fletcher checksum no longer holds
    gga = _gga()
    bad_gga = gga.replace(b"*", b"*0", 1)[:-4] + b"\r\n"  # a checksum that is not the XOR
    data = gga + bytes(bad) + good + bad_gga
    frames, f = _frame_all(data)
    _assert_every_byte_once(frames, data)
    bads = [fr for fr in frames if isinstance(fr, BadFrame)]
    assert [(b.offset, b.reason, b.data) for b in bads] == [(len(gga), "ubx checksum", b"\xb5")]
    assert [fr.offset for fr in frames if isinstance(fr, UbxFrame)] == [len(gga) + len(bad)]
    lines = [fr for fr in frames if isinstance(fr, TextLine)]
    oks = [s.ok for ln in lines for s in ln.nmea.sentences]
    assert oks == [True, False]
    assert f.counts["bad ubx checksum"] == 1


def test_nmea_bad_checksum_fixture_and_line_problems():
    frames, _ = _frame_all((FIXTURES / "bad_checksum_rmc.nmea").read_bytes(), kinds=("nmea",))
    oks = [s.ok for fr in frames for s in fr.nmea.sentences]
    assert sorted(oks) == [False, False, True]  # README: 1 valid GNRMC, 2 bad checksums
    assert scan_nmea_line(b"\x00\x01\x02\n").problem == NON_NMEA
    assert scan_nmea_line(b"$GPGGA,123519,4807.038\r\n").problem == TRUNCATED_SENTENCE
    assert scan_nmea_line(b"$$$ hello\n").problem == JUNK_LINE
    two = scan_nmea_line(b"\xb5" + _gga().strip() + b"garbage" + _gga().strip() + b"$GPRMC,1\n")
    assert [s.ok for s in two.sentences] == [True, True] and two.problem == TRUNCATED_SENTENCE
    assert scan_nmea_line(b"  \r\n") == scan_nmea_line(b"") and scan_nmea_line(b"").problem is None


def test_truncated_frame_at_the_end_and_the_live_limits():
    ack = _ack(0x8A)
    frames, f = _frame_all(b"abc\n" + ack[:-3], kinds=("ubx",))
    assert isinstance(frames[-1], Truncated) and frames[-1].offset == 4 and frames[-1].data == ack[:-3]
    assert f.counts["truncated ubx frames"] == 1
    # a declared UBX length beyond the limit is a false sync: one byte consumed, the real frame after it found
    false_sync = b"\xb5\x62\x01\x07\xff\xff"
    frames, _ = _frame_all(false_sync + ack, max_ubx_payload=8192)
    assert isinstance(frames[0], BadFrame) and frames[0].reason == "ubx length"
    assert [fr.offset for fr in frames if isinstance(fr, UbxFrame)] == [len(false_sync)]
    # a line that never ends is garbage once past the limit (a wrong baud rate)
    f = Framer(max_line_bytes=100)
    assert f.feed(b"x" * 100) == []
    out = f.feed(b"y")
    assert len(out) == 1 and isinstance(out[0], Garbage) and out[0].reason == "no line end" and len(out[0].data) == 101
    # a lone B5 at the end of a chunk waits: it may start a sync
    f = Framer(kinds=("ubx",))
    assert f.feed(b"zz" + ack[:1]) == [Garbage(0, b"zz", "outside frames")]
    assert f.feed(ack[1:]) == [UbxFrame(2, ack)]


def test_checksums_against_the_libraries():
    rng = np.random.default_rng(11)
    for n in (0, 1, 3, 50, 1000):
        body = rng.integers(0, 256, n, dtype=np.uint8).tobytes()
        assert crc24q(body) == calc_crc24q(body)
    for frame in synthetic_rtcm(3, seed=2):
        assert crc24q(frame) == 0
    ack = _ack(0x8A)
    assert ubx_checksum(ack[2:-2]) == ack[-2:]


def test_unknown_kinds_are_refused():
    with pytest.raises(ValueError, match="frame kinds"):
        Framer(kinds=("nmea", "sbf"))
