"""Issue 26 point 3: the readers forgive what a real logger does untidily and stay strict where data is wrong.

The issue's rows, each on a copy of the bundled real drive: two adjacent CAN samples swapped in
yaw_rate.csv (sorted, counted, not fatal), a semicolon-separated CSV (read, said), wheels/yaw/IMU
stamped in milliseconds (converted, said); each run gives the original's track (eval lateral mean
within 2 cm). And what stays an error: a big backwards step (file and line named), a header that
looks semicolon-separated but lacks a column, mixed decimal marks, stamps whose unit the data
cannot tell. The CSV row reader, the pyarrow path and parquet decide alike.
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from rtkdr.cli.main import app
from rtkdr.io import tables, timescale
from rtkdr.io.drive import load_drive
from rtkdr.io.errors import DriveFormatError, ReadReport
from rtkdr.io.schema import Stream

TABLES = ("gnss.csv", "wheels.csv", "yaw_rate.csv", "imu.csv", "reference.csv", "segments.csv", "drive.toml")


def _copy(src: Path, dst: Path) -> Path:
    dst.mkdir(parents=True)
    for name in TABLES:
        shutil.copy(src / name, dst / name)
    return dst


def _lines(path: Path) -> list[str]:
    return path.read_text(encoding="utf-8").splitlines(keepends=True)


def _data_index(lines: list[str]) -> list[int]:
    """Indices of the data lines (after the comments and the header)."""
    header = next(i for i, ln in enumerate(lines) if not ln.startswith("#"))
    return list(range(header + 1, len(lines)))


def _same(a: list, b: list) -> bool:
    """Two streams of records equal field by field (nan equal to nan)."""
    return len(a) == len(b) and np.array_equal(np.array(a, dtype=float), np.array(b, dtype=float), equal_nan=True)


def _run(drive: Path, tmp: Path) -> tuple[int, str, float]:
    """`rtkdr run` then `rtkdr eval --json`: exit code, run output, fused lateral mean [m] (nan if no run)."""
    runner = CliRunner()
    track = tmp / f"{drive.name}-track.csv"
    res = runner.invoke(app, ["run", str(drive), "-o", str(track)])
    if res.exit_code != 0:
        return res.exit_code, res.output, math.nan
    out = tmp / f"{drive.name}-eval.json"
    ev = runner.invoke(app, ["eval", str(track), str(drive), "--json", str(out)])
    assert ev.exit_code == 0, ev.output
    return 0, res.output, json.loads(out.read_text())["fused"]["lateral"]["mean_m"]


@pytest.fixture(scope="module")
def original(comma_drive_path, tmp_path_factory):
    """The bundled drive's own run: its fused lateral mean [m]."""
    tmp = tmp_path_factory.mktemp("orig")
    code, output, lateral = _run(_copy(comma_drive_path, tmp / "orig"), tmp)
    assert code == 0, output
    return lateral


def test_two_adjacent_can_samples_swapped_in_yaw_rate_are_sorted_and_counted(comma_drive_path, tmp_path, original):
    drive = _copy(comma_drive_path, tmp_path / "swapped")
    path = drive / "yaw_rate.csv"
    lines = _lines(path)
    i = _data_index(lines)[500]
    lines[i], lines[i + 1] = lines[i + 1], lines[i]
    path.write_text("".join(lines), encoding="utf-8")

    d = load_drive(drive)
    rep = next(r for r in d.reports if r.source == "yaw_rate.csv")
    assert rep.fixed == {"yaw_rate.csv: sample out of time order, sorted into place": 1}
    assert rep.examples["yaw_rate.csv: sample out of time order, sorted into place"] == [f"line {i + 2}"]  # the late one, 1-based
    assert rep.n_rejected == 0 and rep.records["yaw_rate"] == len(_data_index(lines))
    assert any("1 sample out of time order" in n and "sorted into place" in n for n in rep.notes)
    assert [s.t_s for s in d.yaw_rate] == [s.t_s for s in load_drive(comma_drive_path).yaw_rate]  # the original order back

    code, output, lateral = _run(drive, tmp_path)
    assert code == 0, output
    assert "sorted into place" in output
    assert abs(lateral - original) < 0.02


def test_a_big_backwards_step_stays_an_error_naming_file_and_line(comma_drive_path, tmp_path):
    drive = _copy(comma_drive_path, tmp_path / "jump")
    path = drive / "yaw_rate.csv"
    lines = _lines(path)
    i = _data_index(lines)[800]
    t, rest = lines[i].split(",", 1)
    lines[i] = f"{float(t) - 2.0:.6f},{rest}"  # 2 s back: a clock fault, not a logger's buffering
    path.write_text("".join(lines), encoding="utf-8")
    back = r"time goes backwards: .*\((1\.9|2\.0)\d* s back"
    with pytest.raises(DriveFormatError, match=rf"yaw_rate.csv, line {i + 1}, column 't_s': {back}"):
        load_drive(drive)
    code, output, _ = _run(drive, tmp_path)
    assert code == 2 and f"yaw_rate.csv, line {i + 1}" in output and "Traceback" not in output


def test_the_reorder_window_comes_from_drive_toml(tmp_path):
    folder = tmp_path / "d"
    folder.mkdir()
    (folder / "wheels.csv").write_text("t_s,speed_mps\n1.00,5\n1.01,5\n1.03,5\n1.02,5\n1.04,5\n")
    assert [w.t_s for w in load_drive(folder).wheels] == [1.0, 1.01, 1.02, 1.03, 1.04]
    (folder / "drive.toml").write_text("[read]\nreorder_window_s = 0\n")  # strict: every backwards step is fatal
    with pytest.raises(DriveFormatError, match=r"wheels.csv, line 5, column 't_s': time goes backwards"):
        load_drive(folder)
    (folder / "wheels.csv").write_text("t_s,speed_mps\n1.0,5\n2.0,5\n3.0,5\n1.5,5\n4.0,5\n")
    with pytest.raises(DriveFormatError, match=r"line 5, column 't_s': time goes backwards: 1.5 after 3.0 \(1.5 s back"):
        load_drive(folder)
    (folder / "drive.toml").write_text("[read]\nreorder_window_s = 2.0\n")
    assert [w.t_s for w in load_drive(folder).wheels] == [1.0, 1.5, 2.0, 3.0, 4.0]
    (folder / "drive.toml").write_text("[read]\nreorder_window_s = -1\n")
    with pytest.raises(DriveFormatError, match=r"section \[read\], key 'reorder_window_s' = -1: must be >= 0"):
        load_drive(folder)


def test_a_late_sample_with_a_stamp_already_seen_is_a_repeated_stamp(tmp_path):
    path = tmp_path / "wheels.csv"
    path.write_text("t_s,speed_mps\n1.00,5\n1.01,6\n1.02,7\n1.01,8\n1.03,9\n")
    rep = ReadReport("wheels.csv")
    tab = tables.read_table(path, ("t_s", "speed_mps"), (), rep)
    assert tab["t_s"].tolist() == [1.0, 1.01, 1.02, 1.03] and tab["speed_mps"].tolist() == [5, 6, 7, 9]  # the first 1.01 kept
    assert rep.rejected == {"wheels.csv: repeated time stamp": 1} and not rep.fixed


@pytest.mark.parametrize("sep, name", [(";", "semicolon"), ("\t", "tab")])
def test_a_semicolon_or_tab_separated_csv_is_read_and_said(comma_drive_path, tmp_path, original, sep, name):
    drive = _copy(comma_drive_path, tmp_path / f"sep-{name}")
    for table in ("gnss.csv", "wheels.csv"):
        path = drive / table
        path.write_text("".join(ln if ln.startswith("#") else ln.replace(",", sep) for ln in _lines(path)), encoding="utf-8")
    d = load_drive(drive)
    orig = load_drive(comma_drive_path)
    assert _same(d.gnss, orig.gnss) and _same(d.wheels, orig.wheels)
    assert any(f"gnss.csv: {name}-separated" in n for r in d.reports for n in r.notes)
    code, output, lateral = _run(drive, tmp_path)
    assert code == 0, output
    assert f"{name}-separated" in output
    assert abs(lateral - original) < 0.02


def test_decimal_commas_in_a_semicolon_file_are_read_and_counted(comma_drive_path, tmp_path, original):
    drive = _copy(comma_drive_path, tmp_path / "excel")
    path = drive / "gnss.csv"  # as a German Excel saves it: ';' between fields, ',' for the decimal point
    path.write_text("".join(ln if ln.startswith("#") else ln.replace(",", ";").replace(".", ",") for ln in _lines(path)),
                    encoding="utf-8")
    d = load_drive(drive)
    assert _same(d.gnss, load_drive(comma_drive_path).gnss)
    rep = d.reports[0]
    assert rep.fixed["gnss.csv: decimal comma read as a decimal point"] > 3 * len(d.gnss)
    assert any("decimal commas read as decimal points" in n and "first on line 3" in n for n in rep.notes)
    code, output, lateral = _run(drive, tmp_path)
    assert code == 0 and abs(lateral - original) < 0.02


def test_mixed_decimal_marks_are_refused_naming_the_line(tmp_path):
    path = tmp_path / "gnss.csv"
    path.write_text("t_s;lat_deg;lon_deg\n1,0;37,4;127,1\n1,1;37.40001;127,1\n")
    with pytest.raises(DriveFormatError, match=r"gnss.csv, line 3, column 'lat_deg': '37.40001' has a decimal point, "
                                               r"but line 2 writes a decimal comma"):
        tables.read_table(path, ("t_s", "lat_deg", "lon_deg"))


def test_a_header_that_looks_semicolon_separated_but_lacks_a_column_is_named_so(tmp_path):
    folder = tmp_path / "d"
    folder.mkdir()
    (folder / "gnss.csv").write_text("# a comment, with a comma\nt_s;lat_deg;height_m\n1;37.4;10\n")
    with pytest.raises(DriveFormatError, match=r"gnss.csv, line 2, column 'lon_deg': looks semicolon-separated "
                                               r"\(header split at the semicolon: t_s, lat_deg, height_m\) but has no column 'lon_deg'"):
        load_drive(folder)
    (folder / "gnss.csv").write_text("t_s lat_deg lon_deg\n1 37.4 127.1\n")
    with pytest.raises(DriveFormatError, match=r"missing required column 't_s' .*only comma-, semicolon- and tab-separated"):
        load_drive(folder)
    code = CliRunner().invoke(app, ["run", str(folder), "-o", str(tmp_path / "t.csv")])
    assert code.exit_code == 2 and "Traceback" not in code.output


def _restamp(path: Path, per_s: int) -> None:
    out = []
    for ln in _lines(path):
        if ln.startswith("#") or ln.startswith("t_s"):
            out.append(ln)
            continue
        t, rest = ln.split(",", 1)
        out.append(f"{float(t) * per_s:.{max(0, 6 - len(str(per_s)) + 1)}f},{rest}")
    path.write_text("".join(out), encoding="utf-8")


def test_wheels_yaw_and_imu_stamped_in_milliseconds_are_converted_and_said(comma_drive_path, tmp_path, original):
    drive = _copy(comma_drive_path, tmp_path / "ms")
    for table in ("wheels.csv", "yaw_rate.csv", "imu.csv"):
        _restamp(drive / table, 1000)
    d = load_drive(drive)
    orig = load_drive(comma_drive_path)
    for got, want in ((d.wheels, orig.wheels), (d.yaw_rate, orig.yaw_rate), (d.imu, orig.imu)):
        assert len(got) == len(want)
        assert np.max(np.abs(np.array([s.t_s for s in got]) - [s.t_s for s in want])) < 1e-6
    notes = [n for r in d.reports for n in r.notes]
    for table in ("wheels.csv", "yaw_rate.csv", "imu.csv"):
        assert any(n.startswith(f"{table}: t_s is in ms, converted to seconds") and "cover gnss.csv's time in ms" in n for n in notes)
    assert not any(n.startswith(("gnss.csv", "reference.csv")) for n in notes)
    code, output, lateral = _run(drive, tmp_path)
    assert code == 0, output
    assert "t_s is in ms" in output and "the track is empty" not in output
    assert abs(lateral - original) < 0.02


def test_a_swap_in_a_millisecond_file_is_sorted_and_a_big_step_still_fatal(comma_drive_path, tmp_path):
    drive = _copy(comma_drive_path, tmp_path / "ms-swap")
    _restamp(drive / "imu.csv", 1_000_000)  # microseconds
    path = drive / "yaw_rate.csv"
    _restamp(path, 1000)
    lines = _lines(path)
    i = _data_index(lines)[300]
    lines[i], lines[i + 1] = lines[i + 1], lines[i]  # ~11 ms: inside the window, which is in seconds whatever the unit
    path.write_text("".join(lines), encoding="utf-8")
    d = load_drive(drive)
    assert sum(r.fixed.total() for r in d.reports) == 1
    assert any(n.startswith("imu.csv: t_s is in us") for r in d.reports for n in r.notes)
    t, rest = lines[i + 300].split(",", 1)
    lines[i + 300] = f"{float(t) - 600.0:.3f},{rest}"  # 600 ms back: beyond the 0.5 s window
    path.write_text("".join(lines), encoding="utf-8")
    with pytest.raises(DriveFormatError, match=rf"yaw_rate.csv, line {i + 301}, column 't_s': time goes backwards.*\(0\.\d+ s back"):
        load_drive(drive)


def test_the_bundled_drive_is_read_as_it_is(comma_drive_path):
    """Seconds, comma-separated and in order: nothing converted, sorted or mended (the columns are what they were, so
    is its track), and the columnar path still takes it."""
    d = load_drive(comma_drive_path)
    for rep in d.reports:
        assert not rep.fixed and not any("t_s is in" in n or "separated" in n or "out of time order" in n for n in rep.notes), rep
    pytest.importorskip("pyarrow")
    assert tables._read_fast(comma_drive_path / "imu.csv", ("t_s",), ("gyro_z_dps",), (), "t_s") is not None


def _report_unit(t, stream, clock=None):
    rep = ReadReport("x.csv")
    return timescale.time_unit(np.asarray(t, dtype=float), stream, clock, Path("x.csv"), rep), rep.notes


def test_the_unit_rule_known_answers():
    t = 1.7e9 + np.arange(0.0, 60.0, 0.02)  # 50 Hz on the unix clock
    gnss = timescale.Clock(t_first_s=1.7e9, t_last_s=1.7e9 + 60.0, name="gnss.csv")
    assert _report_unit(t, Stream.WHEELS, gnss) == (1, [])
    assert _report_unit(t * 1000, Stream.WHEELS, gnss)[0] == 1000
    assert _report_unit(t * 1e6, Stream.IMU, gnss)[0] == 1_000_000
    assert _report_unit(t * 1e9, Stream.IMU, gnss)[0] == 1_000_000_000
    assert _report_unit(t * 1000, Stream.WHEELS, None)[0] == 1000  # no GNSS table: unix time in ms, and the period
    # relative clocks: GNSS seconds from 0, the wheels in ms from 0 (the clock says ms, and the period)
    rel = timescale.Clock(t_first_s=0.0, t_last_s=60.0, name="gnss.csv")
    assert _report_unit(np.arange(0.0, 60.0, 0.01) * 1000, Stream.WHEELS, rel)[0] == 1000
    # a sparse stream in seconds on the GNSS clock stays seconds though its period is implausible
    assert _report_unit(np.arange(0.0, 60.0, 10.0), Stream.WHEELS, rel)[0] == 1
    assert _report_unit(1.7e9 + np.arange(0.0, 60.0, 0.1), Stream.GNSS, None)[0] == 1
    assert _report_unit((1.7e9 + np.arange(0.0, 60.0, 0.1)) * 1000, Stream.GNSS, None)[0] == 1000
    assert _report_unit([5.0], Stream.WHEELS, rel)[0] == 1  # one sample: nothing to go on, seconds
    # a GNSS table from another day: no unit puts the wheels on its clock; their period says seconds
    other_day = timescale.Clock(t_first_s=1.7e9 - 86400.0, t_last_s=1.7e9 - 86340.0, name="gnss.csv")
    assert _report_unit(t, Stream.WHEELS, other_day)[0] == 1


def test_stamps_that_are_not_seconds_but_could_be_two_units_are_refused(tmp_path):
    folder = tmp_path / "d"
    folder.mkdir()  # 1 Hz in ms or 1 kHz in us, from 0, and no GNSS to compare with: the data cannot say
    (folder / "wheels.csv").write_text("t_s,speed_mps\n" + "".join(f"{k * 1000},5\n" for k in range(50)))
    with pytest.raises(DriveFormatError, match=r"wheels.csv, column 't_s': t_s is not in seconds \(the median step 1000 is "
                                               r"1 s in ms, 0.001 s in us; .*it could be ms or us"):
        load_drive(folder)


@pytest.mark.parametrize("repeated", [False, True])
def test_the_three_readers_sort_skip_and_convert_alike(tmp_path, repeated):
    """Row reader, pyarrow path and parquet on one untidy table: same columns, same counts, same notes."""
    pa = pytest.importorskip("pyarrow")
    import pyarrow.parquet as pq

    rng = np.random.default_rng(5)
    n = 4000
    t = 1.7e12 + np.cumsum(rng.uniform(5.0, 15.0, n)).round(3)  # ms on the unix clock
    v = rng.normal(10.0, 1.0, n).round(6)
    for i in (100, 2000, 3500):
        t[i], t[i + 1] = t[i + 1], t[i]  # swapped pairs
    if repeated:
        t[2500] = t[2498]  # a late repeated stamp: the row reader's (it tells a duplicate row from it), not pyarrow's
    csv_path = tmp_path / "x.csv"
    csv_path.write_text("t_s,speed_mps\n" + "".join(f"{a:.3f},{b:.6f}\n" for a, b in zip(t.tolist(), v.tolist())))
    pq.write_table(pa.table({"t_s": t, "speed_mps": v}), tmp_path / "x.parquet")
    rules = tables.TimeRules(unit=lambda ts, path, rep: timescale.time_unit(ts, Stream.WHEELS, None, path, rep))

    def read(kind):
        rep = ReadReport("x")
        if kind == "rows":
            tab = tables._read_rows(csv_path, ("t_s", "speed_mps"), (), rep, (), "t_s", "wheels", rules=rules)
        elif kind == "arrow":
            fast = tables._read_fast(csv_path, ("t_s", "speed_mps"), (), (), "t_s")
            if repeated:
                assert fast is None
                return None
            tab = tables.in_time_order(fast[0], "t_s", rep, rules)
        else:
            tab = tables.read_table(tmp_path / "x.parquet", ("t_s", "speed_mps"), (), rep, kind="wheels", rules=rules)
        strip = lambda c: {k.split(": ", 1)[1]: n for k, n in c.items()}  # noqa: E731 (reasons name the file)
        return tab, strip(rep.rejected), strip(rep.fixed), [n.split(": ", 1)[1] for n in rep.notes]

    rows, arrow, parquet = read("rows"), read("arrow"), read("parquet")
    assert rows[1] == ({"repeated time stamp": 1} if repeated else {})
    assert rows[2] == {"sample out of time order, sorted into place": 3}
    assert rows[3][0].startswith("t_s is in ms, converted to seconds") and "3 samples out of time order" in rows[3][1]
    assert (np.diff(rows[0]["t_s"]) > 0).all() and len(rows[0]) == n - repeated
    for other in (parquet,) if repeated else (arrow, parquet):
        for c in ("t_s", "speed_mps"):
            assert np.array_equal(other[0][c].view(np.int64), rows[0][c].view(np.int64)), c
        assert other[1:] == rows[1:]
    assert np.array_equal(parquet[0].lines, rows[0].lines - 1)  # rows, not lines: no header line
    assert repeated or np.array_equal(arrow[0].lines, rows[0].lines)
