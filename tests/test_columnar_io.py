"""Columnar I/O (issue 13.1): the pyarrow fast path reads exactly what the row reader reads, and a file
it cannot vouch for goes to the row reader, which finds the bad line; the vectorised merge is
heapq.merge; the column-at-a-time track writer writes the reference bytes."""

from __future__ import annotations

import heapq
from pathlib import Path
from operator import attrgetter

import numpy as np
import pytest

from rtkdr.core.types import Imu, WheelSpeed, YawRate
from rtkdr.io import tables
from rtkdr.io.drive import load_drive
from rtkdr.io.errors import DriveFormatError, ReadReport
from rtkdr.io import csv_cells
from rtkdr.io.track import format_column, read_track_csv, write_track_csv
from rtkdr.replay.run import time_merge

pytest.importorskip("pyarrow")

COLS = ("t_s", "a_mps", "b_deg")


def _write(path, rows, header="t_s,a_mps,b_deg", prefix=""):
    path.write_text(prefix + header + "\n" + "".join(r + "\n" for r in rows), encoding="utf-8")
    return path


def _clean_rows(n=500, seed=4):
    rng = np.random.default_rng(seed)
    t = 1.7e9 + np.cumsum(rng.uniform(0.001, 0.05, n))
    a = rng.normal(0, 30, n)
    b = rng.normal(0, 1e-3, n)
    return [f"{ti:.6f},{ai!r},{bi:.9e}" for ti, ai, bi in zip(t.tolist(), a.tolist(), b.tolist())]


def _same(fast: tables.Table, slow: tables.Table) -> None:
    assert set(fast.columns) == set(slow.columns)
    for c in slow.columns:
        # bit for bit (a -0.0 or the last digit of a parse would show here)
        assert np.array_equal(fast.columns[c].view(np.int64), slow.columns[c].view(np.int64)), c
    assert np.array_equal(fast.lines, slow.lines)
    assert fast.text_columns == slow.text_columns


def test_clean_file_takes_the_fast_path_and_matches_the_row_reader(tmp_path):
    path = _write(tmp_path / "x.csv", _clean_rows() + ["1800000000.5,,7"], header="t_s,a_mps,b_deg", prefix="# comment\n\n")
    fast = tables._read_fast(path, ("t_s",), ("a_mps", "b_deg"), (), "t_s")
    assert fast is not None, "a clean file must not fall back to the row reader"
    slow = tables._read_rows(path, ("t_s",), ("a_mps", "b_deg"), ReadReport("x"), (), "t_s", "rows")
    _same(fast[0], slow)
    assert fast[0].lines[0] == 4  # two prefix lines and the header
    assert np.isnan(fast[0]["a_mps"][-1])  # an empty optional field is nan


@pytest.mark.parametrize(
    "bad_row, reason",
    [
        ("{t},,1.0", "empty required field 'a_mps'"),
        ("{t},nan,1.0", "nan/inf required field 'a_mps'"),
        ("{t},1.0", "wrong number of fields"),
        ("# a comment in the middle", None),
        ("", None),
        ('"{t}",1.0,2.0', None),
    ],
)
def test_a_bad_row_is_located_and_counted_as_the_row_reader_does(tmp_path, bad_row, reason):
    rows = _clean_rows(300)
    t_mid = float(rows[150].split(",")[0]) + 1e-4
    rows.insert(151, bad_row.format(t=f"{t_mid:.6f}"))
    path = _write(tmp_path / "x.csv", rows)
    assert tables._read_fast(path, ("t_s", "a_mps"), ("b_deg",), (), "t_s") is None
    rep = ReadReport("x.csv")
    tab = tables.read_table(path, ("t_s", "a_mps"), ("b_deg",), rep)
    ref_rep = ReadReport("x.csv")
    ref = tables._read_rows(path, ("t_s", "a_mps"), ("b_deg",), ref_rep, (), "t_s", "rows")
    _same(tab, ref)
    assert rep.rejected == ref_rep.rejected and rep.examples == ref_rep.examples
    if reason is not None:
        assert rep.rejected == {f"x.csv: {reason}": 1}
        assert rep.examples[f"x.csv: {reason}"] == ["line 153"]  # header is line 1, the bad row the 152nd row


def test_fatal_errors_name_the_exact_line(tmp_path):
    rows = _clean_rows(200)
    rows[120] = rows[120].split(",")[0] + ",1.5x,2"
    path = _write(tmp_path / "x.csv", rows)
    with pytest.raises(DriveFormatError) as err:
        tables.read_table(path, ("t_s", "a_mps"), ("b_deg",))
    assert (err.value.line, err.value.column) == (122, "a_mps") and "not a number: '1.5x'" in str(err.value)
    rows = _clean_rows(200)
    t80, rest = rows[80].split(",", 1)
    rows[81] = f"{float(t80) - 2.0:.6f},{rest}"  # 2 s back: beyond the reorder window (a swap is sorted: test_readers_untidy.py)
    with pytest.raises(DriveFormatError, match="time goes backwards") as err:
        tables.read_table(_write(tmp_path / "y.csv", rows), ("t_s",), ("a_mps",))
    assert err.value.line == 83


def test_repeated_stamps_and_duplicates_are_counted(tmp_path):
    rows = _clean_rows(100)
    rows.insert(40, rows[39])  # duplicate row
    rows.insert(60, rows[59].split(",")[0] + ",1.0,2.0")  # same stamp, other values
    rep = ReadReport("x.csv")
    tab = tables.read_table(_write(tmp_path / "x.csv", rows), ("t_s",), ("a_mps", "b_deg"), rep)
    assert len(tab) == 100
    assert rep.rejected == {"x.csv: duplicate row": 1, "x.csv: repeated time stamp": 1}


def test_bundled_drive_tables_take_the_fast_path_bit_identically():
    from importlib.resources import files

    folder = files("rtkdr.data") / "comma2k19-rav4-highway"
    for name, req, opt in [("gnss.csv", ("t_s", "lat_deg", "lon_deg"), ("height_m", "fix", "h_std_m")),
                           ("wheels.csv", ("t_s",), ("fl_mps", "fr_mps", "rl_mps", "rr_mps")),
                           ("yaw_rate.csv", ("t_s", "yaw_rate_dps"), ()),
                           ("imu.csv", ("t_s",), ("acc_x_mps2", "acc_z_mps2", "gyro_y_dps"))]:
        fast = tables._read_fast(folder / name, req, opt, (), "t_s")
        assert fast is not None, name
        _same(fast[0], tables._read_rows(folder / name, req, opt, ReadReport(name), (), "t_s", "rows"))
    drive = load_drive(folder)
    assert len(drive.wheels) > 1000 and all(r.n_rejected == 0 for r in drive.reports[:4])


def test_time_merge_is_heapq_merge_ties_included():
    rng = np.random.default_rng(2)
    t = np.round(np.sort(rng.uniform(0, 10, 3000)), 2)  # many equal stamps across streams
    yaw = [YawRate(x, 0.1) for x in t[::3]]
    imu = [Imu(x) for x in t[1::3]]
    wheels = [WheelSpeed(x, 1.0) for x in t[::2]]
    streams = [yaw, imu, wheels]
    ref = list(heapq.merge(*streams, key=attrgetter("t_s")))
    got = time_merge(streams)
    assert [type(s).__name__ for s in got] == [type(s).__name__ for s in ref] and got == ref
    shuffled = [yaw[::-1], imu, wheels]  # a stream out of order: heapq.merge's own order is kept
    assert time_merge(shuffled) == list(heapq.merge(*shuffled, key=attrgetter("t_s")))


@pytest.mark.parametrize("fmt", ["%.4f", "%.6f", "%.9f", "%.5f", "%.0f", "%.2f"])
def test_fixed_formatting_is_pythons(fmt):
    rng = np.random.default_rng(7)
    values = np.concatenate([
        rng.normal(0, 1, 20000), rng.normal(0, 1e-4, 20000), 1.7e9 + rng.uniform(0, 1e4, 20000),
        np.round(rng.normal(0, 100, 20000), 4) + 5e-5,  # right at a rounding boundary
        [0.0, -0.0, 0.5, 1.5, 2.5, -0.5, 0.00005, -0.00005, 0.99999, 9.99995, 1e15, 3e16, -1e300, np.nan, np.inf, -np.inf, 5e-324],
    ])
    assert csv_cells.fixed(values, fmt).strings() == format_column(values, fmt)
    assert csv_cells.fixed(values[:0], fmt).strings() == []
    assert csv_cells.fixed(np.full(3, np.nan), fmt).strings() == ["", "", ""]  # a column with no value at all


def test_packed_rows_are_the_cells_joined():
    texts = ["gnss", "", "blend", "dr;ü", "x"]
    cols = [csv_cells.fixed(np.array([1.5, -0.25, np.nan, 12345.0, -0.0]), "%.3f"), csv_cells.flags(np.array([1, 0, 1, 0, 0], bool)),
            csv_cells.texts(texts), csv_cells.fixed(np.array([7.0, 8.0, 9.0, 10.0, 11.0]), "%.0f")]
    expected = "".join(f"{'%.3f' % a if a == a else ''},{b},{c},{d}\n" for a, b, c, d in
                       zip([1.5, -0.25, float('nan'), 12345.0, -0.0], "10100", texts, ["7", "8", "9", "10", "11"]))
    assert csv_cells.pack(cols).decode("utf-8") == expected
    assert csv_cells.pack([]) == b""


def test_track_writer_round_trip_is_byte_identical(tmp_path):
    from importlib.resources import files

    from rtkdr.replay import run_drive

    result = run_drive(load_drive(files("rtkdr.data") / "comma2k19-rav4-highway"))
    first = tmp_path / "a.csv"
    write_track_csv(result.track, first)
    again = tmp_path / "b.csv"
    write_track_csv(read_track_csv(first), again)
    assert first.read_bytes() == again.read_bytes()
    # and the reference (one Python % per cell) formatting of the first numeric columns
    lines = first.read_text().splitlines()[2:]
    assert [ln.split(",")[0] for ln in lines] == format_column(result.track.t_s, "%.6f")
    assert [ln.split(",")[1] for ln in lines] == format_column(result.track.lat_deg, "%.9f")


def test_vectorised_compass_heading_is_the_scalar_function_bit_for_bit():
    import math

    from rtkdr.core.angles import compass_deg_from_yaw
    from rtkdr.io.projection import compass_deg_from_yaw_array

    rng = np.random.default_rng(3)
    yaw = np.concatenate([rng.uniform(-10, 10, 50000), [math.pi / 2, math.pi / 2 + 1e-17, -1.5 * math.pi, 0.0, -0.0, 1e-300, 1e10, np.nan, np.inf]])
    ref = np.array([compass_deg_from_yaw(y) if math.isfinite(y) else math.nan for y in yaw])
    got = compass_deg_from_yaw_array(yaw)
    finite = np.isfinite(ref)
    assert np.array_equal(ref[finite].view(np.int64), got[finite].view(np.int64))
    assert np.isnan(got[~finite]).all() and (got[finite] < 360.0).all()


def test_schema_units_names_and_si_factors_agree():
    from rtkdr.io import schema

    suffix_unit = {"_deg": "deg", "_dps": "deg/s", "_m": "m", "_mps": "m/s", "_mps2": "m/s^2", "_s": "s", "_ticks": "ticks"}
    for stream, columns in schema.STREAMS.items():
        names = [c.name for c in columns]
        assert len(set(names)) == len(names), stream
        for c in columns:
            unit = next((u for suf, u in sorted(suffix_unit.items(), key=lambda kv: -len(kv[0])) if c.name.endswith(suf)), None)
            if unit is not None and c.kind == schema.Kind.FLOAT:
                assert c.unit == unit, (stream, c.name, c.unit)
            # radians inside: a degree column fills a _rad/_rps field through the DEG factor, and only then
            radian_field = c.field.endswith(("_rad", "_rps"))
            assert radian_field == (c.si_factor == schema.DEG), (stream, c.name, c.field)
        assert [c.name for c in columns if c.required][:1] in (["t_s"], ["t_start_s"]), stream


def test_simulator_writes_at_most_the_formats_decimals(tmp_path):
    from rtkdr.io import schema
    from rtkdr.sim import simulate

    sim = simulate("parking", seed=1)
    for table in sim.tables.values():
        stream = table.name.removesuffix(".csv")
        for name in table.columns:
            fmt = schema.capped_format(stream, name, table.formats.get(name))
            col = {c.name: c for c in schema.STREAMS[schema.Stream(stream)]}.get(name)
            if col is not None and col.kind == schema.Kind.FLOAT and fmt.endswith("f"):
                assert int(fmt[2:-1]) <= col.decimals, (stream, name, fmt)
            # the simulated sensors are never finer than the format: the cap changes nothing (golden files)
            assert fmt == table.formats[name], (stream, name, fmt, table.formats[name])


def test_reading_running_and_writing_a_drive_never_imports_pandas(tmp_path):
    """pa.array()/ChunkedArray.to_numpy() would import pandas (~0.27 s) where it is installed; importing
    pyarrow.compute builds its 300 wrappers (60-80 ms): the track writer formats in numpy (io/csv_cells)."""
    import json
    import subprocess
    import sys

    code = f"""
import json, sys
from pathlib import Path
sys.path.insert(0, {str(Path(__file__).resolve().parent.parent / "benchmarks")!r})
from throughput import write_bench_drive
write_bench_drive(Path({str(tmp_path / "d")!r}), minutes=3.0)  # large enough for the pyarrow path
from rtkdr.cli.main import main
sys.argv = ["rtkdr", "run", {str(tmp_path / "d")!r}, "-o", {str(tmp_path / "t.csv")!r}]
try:
    main()
except SystemExit:
    pass
print(json.dumps(["pyarrow.csv" in sys.modules, "pandas" in sys.modules, "pyarrow.compute" in sys.modules]))
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=True)
    used_pyarrow, used_pandas, used_compute = json.loads(out.stdout.strip().splitlines()[-1])
    assert used_pyarrow and not used_pandas and not used_compute
    assert (tmp_path / "t.csv").stat().st_size > 100_000
