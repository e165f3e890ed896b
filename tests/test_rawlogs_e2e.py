"""Real logs in: the bundled real drives read from their raw logs, described by `rtkdr info`, converted back.

(a) comma2k19 without wheels.csv / yaw_rate.csv: load_drive decodes can.log through the drive.toml
    [can] map; the streams equal the CSV ones and the fused track is the same.
(b) `rtkdr info` on both real drives prints the right counts (and writes them as JSON).
(c) `rtkdr convert` round trips: CSV back through load_drive, Parquet back through pyarrow.
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from rtkdr.cli.main import app
from rtkdr.io.drive import Drive, load_drive
from rtkdr.replay import run_drive

DATA = Path(__file__).parent / "data"
COMMA = DATA / "comma2k19-rav4-highway"
RTKLIB = DATA / "rtklib-drive-0708"
runner = CliRunner()

# Half a unit of the last digit convert writes (rtkdr.io.convert), plus float noise.
CSV_TOL = {"t_s": 5e-7, "deg9": 5e-10 + 1e-12, "m4": 5e-5 + 1e-9, "x6": 5e-7 + 1e-9, "hdop": 5e-4 + 1e-9}
RAD = np.pi / 180.0


@pytest.fixture(scope="module")
def raw_comma(tmp_path_factory) -> Path:
    """The comma2k19 drive with its CAN-derived tables removed: only can.log + DBC can give wheels and yaw rate."""
    folder = tmp_path_factory.mktemp("raw") / "comma-raw"
    shutil.copytree(COMMA, folder)  # the test-data path is a symlink: copytree copies what it points to
    (folder / "wheels.csv").unlink()
    (folder / "yaw_rate.csv").unlink()
    return folder


@pytest.fixture(scope="module")
def comma_csv() -> Drive:
    return load_drive(COMMA)


@pytest.fixture(scope="module")
def comma_raw(raw_comma) -> Drive:
    return load_drive(raw_comma)


# ---------------------------------------------------------------- (a) CAN log in place of the tables


def test_can_log_gives_the_csv_streams(comma_csv, comma_raw):
    assert "can.log" in comma_raw.sources and "wheels.csv" not in comma_raw.sources
    assert len(comma_raw.wheels) == len(comma_csv.wheels) == 4974
    assert len(comma_raw.yaw_rate) == len(comma_csv.yaw_rate) == 4974
    assert {type(w) for w in comma_raw.wheels} == {type(w) for w in comma_csv.wheels}
    w_raw, w_csv = np.array(comma_raw.wheels, dtype=float), np.array(comma_csv.wheels, dtype=float)
    np.testing.assert_array_equal(w_raw[:, 0], w_csv[:, 0])  # same stamps, to the bit
    np.testing.assert_allclose(w_raw[:, 1:], w_csv[:, 1:], rtol=0, atol=1e-5)
    y_raw, y_csv = np.array(comma_raw.yaw_rate), np.array(comma_csv.yaw_rate)
    np.testing.assert_array_equal(y_raw[:, 0], y_csv[:, 0])
    np.testing.assert_allclose(y_raw[:, 1], y_csv[:, 1], rtol=0, atol=1e-5)
    # the streams that still have tables are untouched
    for name in ("gnss", "imu"):
        np.testing.assert_array_equal(np.array(getattr(comma_raw, name)), np.array(getattr(comma_csv, name)))  # nan == nan here


def test_run_on_raw_logs_gives_the_same_track(comma_csv, comma_raw):
    a, b = run_drive(comma_csv).track, run_drive(comma_raw).track
    assert len(a) == len(b) == 4974
    np.testing.assert_array_equal(a.t_s, b.t_s)
    np.testing.assert_array_equal(a.mode, b.mode)
    assert set(a.mode) >= {"gnss"}  # a real fused run, not an all-init track
    fused = np.isfinite(a.east_m)
    np.testing.assert_array_equal(fused, np.isfinite(b.east_m))
    assert fused.mean() > 0.9
    assert np.max(np.hypot(a.east_m[fused] - b.east_m[fused], a.north_m[fused] - b.north_m[fused])) < 1e-3


# ---------------------------------------------------------------- (b) rtkdr info on the real drives


def _row(output: str, stream: str) -> list[str]:
    """The cells of a stream's row in the first (streams) table of `rtkdr info`."""
    line = next(l for l in output.splitlines() if re.match(rf"\s*{stream}\s+\d", l))
    return line.split()


def test_info_comma(tmp_path):
    out = tmp_path / "info.json"
    res = runner.invoke(app, ["info", str(COMMA), "--json", str(out)])
    assert res.exit_code == 0, res.output
    counts = {"gnss": 579, "wheels": 4974, "yaw_rate": 4974, "imu": 6256, "reference": 1200}
    for stream, n in counts.items():
        assert _row(res.output, stream)[1] == str(n), stream
    assert "form four (4974)" in res.output and "rejected records: none" in res.output
    j = json.loads(out.read_text())
    assert {s["name"]: s["n"] for s in j["streams"]} == counts
    assert {s["name"]: s["sources"] for s in j["streams"]}["wheels"] == ["wheels.csv"]
    assert j["gnss_quality"]["histogram"] == {"1": 579} and j["gnss_quality"]["h_std_median_m"] is None
    gnss = next(s for s in j["streams"] if s["name"] == "gnss")
    assert gnss["rate_hz"] == pytest.approx(10.0, abs=0.01) and gnss["start_utc"].startswith("2018-08-02T16:14:48.299")


def test_info_comma_from_can_log(raw_comma):
    res = runner.invoke(app, ["info", str(raw_comma)])
    assert res.exit_code == 0, res.output
    assert _row(res.output, "wheels")[1] == "4974" and _row(res.output, "yaw_rate")[1] == "4974"
    assert re.search(r"wheels \*\s+0\.034\s+0\s", res.output)  # the time-checks row, marked as recorded order
    assert re.search(r"can\.log\s+can frames 135468", res.output)


def test_info_rtklib(tmp_path):
    out = tmp_path / "info.json"
    res = runner.invoke(app, ["info", str(RTKLIB), "--json", str(out)])
    assert res.exit_code == 0, res.output
    assert _row(res.output, "gnss")[1] == "2197" and _row(res.output, "imu")[1] == "54858"
    assert re.search(r"4\s+rtk fixed\s+2189\s+99\.6 %", res.output)
    assert re.search(r"5\s+rtk float\s+8\s+0\.4 %", res.output)
    assert "no speed source" in res.output and "gyro_z is used as the yaw rate" in res.output
    j = json.loads(out.read_text())
    assert j["gnss_quality"]["histogram"] == {"4": 2189, "5": 8}
    assert j["gnss_quality"]["h_std_median_m"] == pytest.approx(0.014, abs=0.002)
    assert {s["name"] for s in j["streams"]} == {"gnss", "imu"} and j["wheels"] is None
    assert any("raw/gnss_1934_sf.pos" in n and "not used" in n for n in j["notes"])


# ---------------------------------------------------------------- (c) convert round trips


def _same_records(a: list, b: list, tol: dict[int, float]) -> None:
    """Records (NamedTuples) equal field by field within tol[field index] (default: exact, nan == nan)."""
    assert len(a) == len(b)
    if not a:
        return
    x, y = np.array(a, dtype=float), np.array(b, dtype=float)
    for i in range(x.shape[1]):
        np.testing.assert_allclose(y[:, i], x[:, i], rtol=0, atol=tol.get(i, 0.0), err_msg=f"field {a[0]._fields[i]}")


def _assert_round_trip(src: Drive, back: Drive) -> None:
    t, d9, m4, x6 = CSV_TOL["t_s"], CSV_TOL["deg9"], CSV_TOL["m4"], CSV_TOL["x6"]
    # GnssFix: t, lat, lon, height, fix, h_std, std_n, std_e, num_sv, hdop, speed, course (rad; written in deg, 6)
    _same_records(src.gnss, back.gnss, {0: t, 1: d9, 2: d9, 3: m4, 5: m4, 6: m4, 7: m4, 9: CSV_TOL["hdop"], 10: x6, 11: x6 * RAD})
    _same_records(src.wheels, back.wheels, {0: t, 1: x6, 2: x6, 3: x6, 4: x6})
    assert {type(w) for w in src.wheels} == {type(w) for w in back.wheels}
    _same_records(src.yaw_rate, back.yaw_rate, {0: t, 1: x6 * RAD})
    _same_records(src.imu, back.imu, {0: t, 1: x6, 2: x6, 3: x6, 4: x6 * RAD, 5: x6 * RAD, 6: x6 * RAD})
    assert (src.reference is None) == (back.reference is None)
    if src.reference is not None:
        for name, tol in (("t_s", t), ("lat_deg", d9), ("lon_deg", d9), ("height_m", m4), ("heading_deg", m4), ("speed_mps", x6)):
            np.testing.assert_allclose(getattr(back.reference, name), getattr(src.reference, name), rtol=0, atol=tol, err_msg=name)
    assert [s.label for s in back.segments] == [s.label for s in src.segments]
    np.testing.assert_allclose([s.t_start_s for s in back.segments], [s.t_start_s for s in src.segments], rtol=0, atol=t)
    assert back.name == src.name
    assert all(not r.rejected for r in back.reports), [r.summary() for r in back.reports]


@pytest.mark.parametrize("which", ["comma-raw", "rtklib"])
def test_convert_csv_round_trip(which, raw_comma, comma_raw, tmp_path):
    folder = raw_comma if which == "comma-raw" else RTKLIB
    out = tmp_path / "out"
    res = runner.invoke(app, ["convert", str(folder), "-o", str(out)])
    assert res.exit_code == 0, res.output
    src = comma_raw if which == "comma-raw" else load_drive(RTKLIB)
    back = load_drive(out)
    _assert_round_trip(src, back)
    # everything came from the tables written: no raw log in the output to stand in for them
    assert set(back.sources) <= {"gnss.csv", "wheels.csv", "yaw_rate.csv", "imu.csv", "reference.csv", "segments.csv"}
    toml = (out / "drive.toml").read_text()
    # the source's drive.toml, with a [can] log = "..." it did not copy kept as a comment
    original = re.sub(r"(?m)^(\s*log\s*=.*)$", r"# not copied by rtkdr convert: \1", (folder / "drive.toml").read_text())
    assert toml.startswith("# converted by rtkdr") and original in toml
    assert (out / "LICENSE").read_bytes() == (folder / "LICENSE").read_bytes()
    header = [l for l in (out / "yaw_rate.csv" if which == "comma-raw" else out / "imu.csv").read_text().splitlines() if not l.startswith("#")][0]
    assert header.endswith("_dps")  # edge units in the names


def test_convert_parquet_reads_back_with_pyarrow(raw_comma, comma_raw, tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    out = tmp_path / "pq"
    res = runner.invoke(app, ["convert", str(raw_comma), "-o", str(out), "--format", "parquet"])
    assert res.exit_code == 0, res.output
    d = comma_raw
    w = pq.read_table(out / "wheels.parquet")
    assert w.column_names == ["t_s", "fl_mps", "fr_mps", "rl_mps", "rr_mps", "reverse"]
    np.testing.assert_array_equal(w.to_pydict()["t_s"], [r.t_s for r in d.wheels])  # full precision, not printed
    np.testing.assert_array_equal(w.column("rr_mps").to_numpy(), [r.rr_mps for r in d.wheels])
    assert w.schema.field("reverse").type == "bool"
    y = pq.read_table(out / "yaw_rate.parquet").to_pydict()
    np.testing.assert_allclose(y["yaw_rate_dps"], np.degrees([r.yaw_rate_rps for r in d.yaw_rate]), rtol=1e-15)
    g = pq.read_table(out / "gnss.parquet")
    assert g.num_rows == 579 and g.schema.field("fix").type == "int64"
    np.testing.assert_array_equal(g.column("lat_deg").to_numpy(), [r.lat_deg for r in d.gnss])
    imu = pq.read_table(out / "imu.parquet")
    np.testing.assert_allclose(imu.column("gyro_z_dps").to_numpy(), np.degrees([r.gyro_z_rps for r in d.imu]), rtol=1e-15)
    ref = pq.read_table(out / "reference.parquet")
    np.testing.assert_array_equal(ref.column("lon_deg").to_numpy(), d.reference.lon_deg)
    assert pq.read_table(out / "segments.parquet").to_pydict()["label"] == ["highway"]
