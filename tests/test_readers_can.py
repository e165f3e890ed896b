"""CAN readers: comma2k19 can.log -> wheels.csv / yaw_rate.csv, ASC/BLF/TRC round trips, the [can] map."""

from __future__ import annotations

import csv
import io
import math
import tomllib
from pathlib import Path

import can
import pytest

from rtkdr.core.types import Imu, WheelSpeed, WheelSpeeds, YawRate
from rtkdr.io.errors import DriveFormatError, ReadReport
from rtkdr.io.readers import ReaderContext, open_reader, parse_can_map

COMMA = Path(__file__).parent / "data" / "comma2k19-rav4-highway"
SLICE_LINES = 4000


def _csv(path: Path) -> list[dict[str, str]]:
    with open(path) as f:
        return list(csv.DictReader(line for line in f if not line.startswith("#")))


@pytest.fixture(scope="module")
def comma_ctx() -> ReaderContext:
    return ReaderContext.from_drive_toml(tomllib.loads((COMMA / "drive.toml").read_text()), COMMA)


@pytest.fixture(scope="module")
def comma_records(comma_ctx):
    rep = ReadReport("can.log")
    return list(open_reader(COMMA / "can.log", report=rep, context=comma_ctx)), rep


def test_comma_wheels_exact(comma_records) -> None:
    recs, rep = comma_records
    wheels = [r for r in recs if isinstance(r, WheelSpeeds)]
    rows = _csv(COMMA / "wheels.csv")
    assert len(wheels) == len(rows) == 4974
    for w, row in zip(wheels, rows):
        assert abs(w.t_s - float(row["t_s"])) < 1e-6
        for k in ("fl_mps", "fr_mps", "rl_mps", "rr_mps"):
            assert abs(getattr(w, k) - float(row[k])) < 1e-5
        assert not w.reverse
    assert rep.records["can frames"] == 135468 and rep.n_rejected == 0


def test_comma_yaw_rate_exact(comma_records) -> None:
    recs, _ = comma_records
    yaw = [r for r in recs if isinstance(r, YawRate)]
    rows = _csv(COMMA / "yaw_rate.csv")
    assert len(yaw) == len(rows)
    for y, row in zip(yaw, rows):
        assert abs(y.t_s - float(row["t_s"])) < 1e-6
        assert abs(math.degrees(y.yaw_rate_rps) - float(row["yaw_rate_dps"])) < 1e-5


def _slice_messages() -> list[can.Message]:
    msgs = []
    with open(COMMA / "can.log") as f:
        for i, line in enumerate(f):
            if i >= SLICE_LINES:
                break
            ts, ch, frame = line.split()
            fid, data = frame.split("#")
            msgs.append(can.Message(timestamp=float(ts[1:-1]), arbitration_id=int(fid, 16), is_extended_id=len(fid) > 3,
                                    data=bytes.fromhex(data), channel=int(ch[3:])))
    return msgs


@pytest.mark.parametrize("fmt,writer,t_tol", [
    ("asc", can.ASCWriter, 1e-3),  # ASC's absolute start time has 1 ms resolution
    ("blf", can.BLFWriter, 1e-6),
    ("trc", can.TRCWriter, 1e-6),
])
def test_python_can_formats_decode_like_candump(tmp_path, comma_ctx, fmt, writer, t_tol) -> None:
    msgs = _slice_messages()
    log = tmp_path / "slice.log"
    with open(COMMA / "can.log") as f:
        log.write_text("".join(next(f) for _ in range(SLICE_LINES)))
    ref = list(open_reader(log, report=ReadReport("ref"), context=comma_ctx))
    out = tmp_path / f"slice.{fmt}"
    with writer(str(out)) as w:
        for m in msgs:
            w.on_message_received(m)
    rep = ReadReport(fmt)
    got = list(open_reader(out, report=rep, context=comma_ctx))
    assert len(ref) > 100 and len(got) == len(ref)
    for a, b in zip(ref, got):
        assert type(a) is type(b)
        assert abs(a.t_s - b.t_s) < t_tol
        assert a[1:] == b[1:]
    # relative times are exact to the microsecond in every format
    assert all(abs((b.t_s - got[0].t_s) - (a.t_s - ref[0].t_s)) < 2e-6 for a, b in zip(ref, got))


def test_dbc_lacking_mapped_signal_is_one_clear_error(tmp_path) -> None:
    dbc = (COMMA / "toyota_new_mc_pt_generated.dbc").read_text()
    broken = "\n".join(l for l in dbc.splitlines() if "SG_ WHEEL_SPEED_RR :" not in l)
    (tmp_path / "broken.dbc").write_text(broken)
    toml = tomllib.loads((COMMA / "drive.toml").read_text())
    toml["can"]["dbc"] = "broken.dbc"
    ctx = ReaderContext.from_drive_toml(toml, tmp_path)
    with pytest.raises(DriveFormatError) as err:
        list(open_reader(COMMA / "can.log", report=ReadReport("x"), context=ctx))
    msg = str(err.value)
    assert "broken.dbc" in msg and "WHEEL_SPEEDS.WHEEL_SPEED_RR" in msg and "wheel_speed_rr" in msg


TEST_DBC = """VERSION ""

BS_:

BU_: ECU

BO_ 256 SPEEDS: 8 ECU
 SG_ V : 0|16@1+ (0.01,0) [0|655] "mph" ECU
 SG_ YAW : 16|16@1- (0.01,0) [-327|327] "rad/s" ECU
 SG_ AX : 32|16@1- (0.001,0) [-32|32] "g" ECU

BO_ 257 GEAR: 1 ECU
 SG_ GEAR_POS : 0|8@1+ (1,0) [0|255] "" ECU

BO_ 258 WFRONT: 4 ECU
 SG_ FL : 0|16@1+ (0.01,0) [0|655] "km/h" ECU
 SG_ FR : 16|16@1+ (0.01,0) [0|655] "km/h" ECU

BO_ 259 WREAR: 4 ECU
 SG_ RL : 0|16@1+ (0.01,0) [0|655] "km/h" ECU
 SG_ RR : 16|16@1+ (0.01,0) [0|655] "km/h" ECU

VAL_ 257 GEAR_POS 0 "P" 1 "R" 2 "N" 3 "D" ;
"""


def _ctx(tmp_path: Path, extra: str = "") -> ReaderContext:
    (tmp_path / "t.dbc").write_text(TEST_DBC)
    toml = tomllib.loads(f"""
[can]
dbc = "t.dbc"
channel = "can0"
vehicle_speed = {{ message = "SPEEDS", signal = "V", unit = "mph" }}
yaw_rate = {{ message = "SPEEDS", signal = "YAW", sign = -1 }}
acc_x = {{ message = "SPEEDS", signal = "AX", unit = "g" }}
gear = {{ message = "GEAR", signal = "GEAR_POS", reverse_value = "R" }}
wheel_speed_fl = {{ message = "WFRONT", signal = "FL", unit = "kph" }}
wheel_speed_fr = {{ message = "WFRONT", signal = "FR", unit = "km/h" }}
wheel_speed_rl = {{ message = "WREAR", signal = "RL", unit = "kph" }}
wheel_speed_rr = {{ message = "WREAR", signal = "RR", unit = "kph" }}
{extra}""")
    return ReaderContext.from_drive_toml(toml, tmp_path)


def _frame(t: float, fid: int, data: bytes, ch: str = "can0") -> str:
    return f"({t:.6f}) {ch} {fid:03X}#{data.hex().upper()}\n"


def test_units_sign_reverse_and_split_wheel_messages(tmp_path) -> None:
    ctx = _ctx(tmp_path)
    speeds = (1000).to_bytes(2, "little") + (-50).to_bytes(2, "little", signed=True) + (-500).to_bytes(2, "little", signed=True) + b"\0\0"
    front = (3600).to_bytes(2, "little") + (7200).to_bytes(2, "little")
    rear = (1800).to_bytes(2, "little") + (900).to_bytes(2, "little")
    log = (
        _frame(1.0, 0x100, speeds)
        + _frame(1.01, 0x102, front)
        + _frame(1.02, 0x103, rear)
        + _frame(1.03, 0x101, bytes([1]))  # gear R
        + _frame(1.04, 0x102, front)
        + _frame(1.05, 0x103, rear)
        + _frame(1.06, 0x100, speeds, ch="can1")  # other bus: filtered out
        + _frame(1.07, 0x100, speeds[:3])  # too short: counted
        + "garbage line\n"
        + _frame(1.08, 0x555, b"\x01")  # unmapped: never decoded
    )
    rep = ReadReport("t.log")
    recs = list(open_reader(io.BytesIO(log.encode()), kind="candump", report=rep, context=ctx))
    ws = [r for r in recs if isinstance(r, WheelSpeed)]
    assert ws == [WheelSpeed(1.0, pytest.approx(10.0 * 0.44704), False)]
    (yaw,) = [r for r in recs if isinstance(r, YawRate)]
    assert yaw.yaw_rate_rps == pytest.approx(0.5)  # sign = -1 applied
    (imu,) = [r for r in recs if isinstance(r, Imu)]
    assert imu.acc_x_mps2 == pytest.approx(-0.5 * 9.80665) and math.isnan(imu.gyro_y_rps)
    wheels = [r for r in recs if isinstance(r, WheelSpeeds)]
    assert len(wheels) == 2  # each emitted when all four have been updated
    assert wheels[0].t_s == 1.02 and wheels[0][1:5] == pytest.approx((10.0, 20.0, 5.0, 2.5)) and not wheels[0].reverse
    assert wheels[1].reverse
    assert rep.rejected["SPEEDS: frame does not decode"] == 1
    assert rep.rejected["malformed candump line"] == 1
    assert rep.records["can frames"] == 9


@pytest.mark.parametrize("bad,match", [
    ('yaw_rate = { message = "SPEEDS", signal = "YAW", unit = "furlong/s" }', "unit"),
    ('acc_z = { message = "SPEEDS", signal = "AX", sign = 2 }', "sign"),
    ('steering = { message = "SPEEDS", signal = "V" }', "unknown key"),
])
def test_bad_can_map_entries(tmp_path, bad, match) -> None:
    with pytest.raises(DriveFormatError, match=match):
        parse_can_map(tomllib.loads(f'dbc = "t.dbc"\n{bad}\n'), tmp_path)


def test_missing_wheel_is_an_error(tmp_path) -> None:
    with pytest.raises(DriveFormatError, match="all four wheels"):
        parse_can_map(tomllib.loads('dbc = "t.dbc"\nwheel_speed_fl = { message = "A", signal = "B", unit = "kph" }\n'), tmp_path)


def test_can_log_without_map_is_fatal() -> None:
    with pytest.raises(DriveFormatError, match=r"\[can\] map"):
        list(open_reader(COMMA / "can.log", report=ReadReport("x")))


def test_a_wrong_channel_names_the_bus_the_messages_are_on(tmp_path) -> None:
    """drive.toml [can] channel = "can5" on a log whose mapped messages are all on can0: said, with the count."""
    import shutil

    from rtkdr.io.drive import load_drive
    from rtkdr.io.missing import missing_stream_message

    src = Path(__file__).parent / "data" / "comma2k19-rav4-highway"
    for name in ("can.log", "toyota_new_mc_pt_generated.dbc", "gnss.csv"):
        shutil.copy(src / name, tmp_path / name)
    toml = (src / "drive.toml").read_text(encoding="utf-8")
    assert 'channel = "can0"' in toml
    (tmp_path / "drive.toml").write_text(toml.replace('channel = "can0"', 'channel = "can5"'), encoding="utf-8")
    d = load_drive(tmp_path)
    assert not d.wheels
    msg = missing_stream_message(d, "wheels")
    assert "WHEEL_SPEEDS: no frame on channel 'can5' (drive.toml [can]); 4974 on can0" in msg
