"""Fuzz every reader: corrupted real data and random bytes never crash, hang or vanish silently.

Contract checked: the only exception is DriveFormatError naming the file (and line
where there is one); records that come out are sane; what does not come out is
counted in the ReadReport.
"""

from __future__ import annotations

import io
import math
import re
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rtkdr.core.types import GnssFix
from rtkdr.io.errors import DriveFormatError, ReadReport
from rtkdr.io.readers import ReaderContext, open_reader

HERE = Path(__file__).parent
NMEA_FILES = sorted((HERE / "fixtures" / "nmea").glob("*.nmea")) + [HERE / "fixtures" / "nmea" / "ublox_f9p_mixed2.log"]
POS = HERE / "data" / "rtklib-drive-0708" / "raw" / "gnss_1934_sf.pos"
COMMA = HERE / "data" / "comma2k19-rav4-highway"
FUZZ = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
CTX = ReaderContext(date=__import__("datetime").date(2024, 1, 1))


def _sane(rec) -> None:
    assert math.isfinite(rec.t_s)
    if isinstance(rec, GnssFix):
        assert abs(rec.lat_deg) <= 90 and abs(rec.lon_deg) <= 180
        assert math.isnan(rec.speed_mps) or 0 <= rec.speed_mps <= 300


@st.composite
def mutated(draw, data: bytes) -> bytes:
    """Real bytes with flipped bytes, cut lines, inserted junk and a truncated end."""
    b = bytearray(data)
    for _ in range(draw(st.integers(0, 8))):
        if not b:
            break
        i = draw(st.integers(0, len(b) - 1))
        op = draw(st.sampled_from(["flip", "cut", "junk", "del"]))
        if op == "flip":
            b[i] ^= draw(st.integers(1, 255))
        elif op == "cut":
            j = b.find(b"\n", i)
            if j > i:
                del b[i:j]
        elif op == "junk":
            b[i:i] = draw(st.binary(min_size=1, max_size=40))
        else:
            del b[i]
    if b and draw(st.booleans()):
        del b[draw(st.integers(0, len(b) - 1)):]
    return bytes(b)


def _run(data: bytes, kind: str | None, ctx: ReaderContext = CTX, name: str = "fuzz.bin"):
    rep = ReadReport(name)
    stream = io.BytesIO(data)
    stream.name = name
    try:
        recs = list(open_reader(stream, kind=kind, report=rep, context=ctx))
    except DriveFormatError as err:
        assert name in str(err)
        return None, rep, err
    for r in recs:
        _sane(r)
    return recs, rep, None


_SENT = re.compile(rb"\$[A-Z][A-Z0-9]{1,9}(?:,[\x20-\x23\x25-\x29\x2b-\x7e]*)?\*")


@FUZZ
@given(st.sampled_from(NMEA_FILES).flatmap(lambda p: mutated(p.read_bytes())))
def test_nmea_mutations(data: bytes) -> None:
    recs, rep, err = _run(data, "nmea")
    assert err is None  # NMEA problems are never fatal
    n_valid = sum(v for k, v in rep.records.items() if k.startswith("nmea "))
    # every $...* sentence is parsed or counted (a cut line may merge two into one: <=)
    assert n_valid + rep.rejected["bad checksum"] == len(_SENT.findall(data))


def _nmea(body: str, good_ck: bool = True) -> bytes:
    ck = 0
    for ch in body.encode():
        ck ^= ch
    return f"${body}*{(ck if good_ck else ck ^ 0x5A):02X}\r\n".encode()


FIELD = st.one_of(
    st.sampled_from(["", "NaN", "nan", "inf", "-1", "1e9", "20000.000", "99999999", "XXXXX", "0", "4807.038", "A", "V"]),
    st.text(alphabet="0123456789.-+eENSWAVK", max_size=12),
)


@FUZZ
@given(st.lists(FIELD, min_size=14, max_size=14), st.lists(FIELD, min_size=12, max_size=12), st.booleans())
def test_nmea_absurd_fields(gga: list[str], rmc: list[str], good_ck: bool) -> None:
    data = _nmea("GPRMC,120000.00," + ",".join(rmc), good_ck) + _nmea("GPGGA,120000.00," + ",".join(gga), good_ck)
    recs, rep, err = _run(data, "nmea")
    assert err is None
    total = sum(v for k, v in rep.records.items() if k.startswith("nmea ")) + rep.rejected["bad checksum"]
    assert total == 2
    assert len(recs) <= 1


@FUZZ
@given(mutated(b"".join(POS.open("rb").readlines()[:60])))
def test_pos_mutations(data: bytes) -> None:
    recs, rep, err = _run(data, "pos")
    if err is not None:
        assert err.line is not None  # a broken column header: fatal, located
        return
    lines = [l for l in data.split(b"\n") if l.strip() and not l.strip().startswith(b"%")]
    field_reasons = {k for k in rep.rejected if "(field set nan)" in k}
    per_line = sum(v for k, v in rep.rejected.items() if k not in field_reasons)
    assert len(recs) + per_line == len(lines)


def _ubx_sample() -> bytes:
    from pyubx2 import GET, UBXMessage

    out = b""
    for i in range(5):
        out += UBXMessage("NAV", "NAV-PVT", GET, iTOW=1000 * i, year=2024, month=1, day=2, hour=3, min=4, second=i,
                          validDate=1, validTime=1, fixType=3, gnssFixOk=1, carrSoln=2, lon=13.4, lat=52.5,
                          height=1000, hAcc=14, velN=100, velE=100).serialize()
        out += _nmea("GNTXT,01,01,02,hello")
    return out + (HERE / "fixtures" / "nmea" / "ublox_mixed_ubx_nmea.log").read_bytes()


@FUZZ
@given(mutated(_ubx_sample()))
def test_ubx_mutations(data: bytes) -> None:
    recs, rep, err = _run(data, "ubx")
    assert err is None


@FUZZ
@given(st.binary(max_size=3000))
def test_random_bytes_any_reader(data: bytes) -> None:
    for kind in (None, "nmea", "ubx", "pos"):
        recs, rep, err = _run(data, kind)
        if err is not None:
            assert kind is None  # only "what is this?" is fatal for random bytes


@pytest.fixture(scope="module")
def comma_ctx() -> ReaderContext:
    return ReaderContext.from_drive_toml(tomllib.loads((COMMA / "drive.toml").read_text()), COMMA)


def _comma_slice() -> bytes:
    with open(COMMA / "can.log", "rb") as f:
        return b"".join(next(f) for _ in range(300))


@FUZZ
@given(data=mutated(_comma_slice()))
def test_candump_mutations(comma_ctx, data: bytes) -> None:
    recs, rep, err = _run(data, "candump", comma_ctx, name="fuzz.log")
    assert err is None
    n_lines = sum(1 for l in data.split(b"\n") if l.strip())
    # every non-blank line is a frame (decoded, unmapped, or rejected later) or a counted malformed line
    unframed = rep.rejected["malformed candump line"] + rep.rejected["malformed candump frame id"]
    assert rep.records["can frames"] + unframed == n_lines


@FUZZ
@given(data=st.binary(min_size=1, max_size=2000), fmt=st.sampled_from(["asc", "blf", "trc"]))
def test_python_can_formats_random_bytes(comma_ctx, data: bytes, fmt: str) -> None:
    recs, rep, err = _run(data, fmt, comma_ctx, name=f"fuzz.{fmt}")
    if err is not None:
        assert f"fuzz.{fmt}" in str(err)


DBC_LINES = (COMMA / "toyota_new_mc_pt_generated.dbc").read_text().splitlines()
MAPPED_LINES = [i for i, l in enumerate(DBC_LINES) if re.match(r" SG_ (WHEEL_SPEED_[FR][LR]|YAW_RATE) :", l)]


@settings(max_examples=10, deadline=None)
@given(st.sets(st.sampled_from(MAPPED_LINES), min_size=1))
def test_dbc_lacking_mapped_signals(tmp_path_factory, drop: set[int]) -> None:
    d = tmp_path_factory.mktemp("dbc")
    (d / "v.dbc").write_text("\n".join(l for i, l in enumerate(DBC_LINES) if i not in drop))
    toml = tomllib.loads((COMMA / "drive.toml").read_text())
    toml["can"]["dbc"] = "v.dbc"
    ctx = ReaderContext.from_drive_toml(toml, d)
    with pytest.raises(DriveFormatError) as err:
        list(open_reader(io.BytesIO(_comma_slice()), kind="candump", report=ReadReport("x"), context=ctx))
    msg = str(err.value)
    assert "v.dbc" in msg
    for i in drop:
        assert DBC_LINES[i].split()[1] in msg  # every missing signal named in the one error
