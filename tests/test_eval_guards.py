"""Issue 26.2: `rtkdr eval` of a track from another drive is exit 3 with a message, not a table of millions of metres
(rtkdr.eval.sanity)."""

from __future__ import annotations

import dataclasses
import shutil

import pytest
from typer.testing import CliRunner

from rtkdr.cli.main import app
from rtkdr.eval.sanity import MAX_MEDIAN_ERROR_M, eval_findings
from rtkdr.io.track import write_track_csv
from rtkdr.replay.sanity import CheckKind

runner = CliRunner()


def _text(result) -> str:
    return " ".join(result.output.split())


@pytest.fixture(scope="module")
def comma_track(comma_drive):
    from rtkdr.replay import run_drive

    return run_drive(comma_drive).track


def _moved(track, north_deg: float = 0.0, east_deg: float = 0.0, dt_s: float = 0.0):
    return dataclasses.replace(track, lat_deg=track.lat_deg + north_deg, lon_deg=track.lon_deg + east_deg, t_s=track.t_s + dt_s)


def test_gnss_of_another_city_on_the_drive_clock_eval_exits_3(comma_drive_path, tmp_path):
    # the row: GNSS of another place stamped on this drive's clock. The run follows it (its GNSS agrees with
    # itself and with the wheels: exit 0); scored against this drive's reference it is 1 degree (111 km) away
    d = tmp_path / "othercity"
    shutil.copytree(comma_drive_path, d, ignore=shutil.ignore_patterns("can.log"))
    lines = (d / "gnss.csv").read_text().splitlines()
    head = next(i for i, ln in enumerate(lines) if ln.startswith("t_s,"))
    cols = lines[head].split(",")
    lat = cols.index("lat_deg")
    moved = [",".join(f"{float(v) + 1.0:.9f}" if j == lat else v for j, v in enumerate(ln.split(","))) for ln in lines[head + 1:]]
    (d / "gnss.csv").write_text("\n".join(lines[:head + 1] + moved) + "\n")
    track = tmp_path / "t.csv"
    r = runner.invoke(app, ["run", str(d), "-o", str(track)])
    assert r.exit_code == 0, r.output
    r = runner.invoke(app, ["eval", str(track), str(comma_drive_path), "--json", str(tmp_path / "m.json")])
    assert r.exit_code == 3, r.output
    text = _text(r)
    assert "error: the track's median horizontal error against the reference of comma2k19-rav4-highway is 111,0" in text
    assert "the track is from another drive or place" in text
    assert "lateral" not in text and not (tmp_path / "m.json").exists()  # no table, no metrics file
    # the drive itself: its own GNSS is 111 km from its reference
    r = runner.invoke(app, ["eval", str(track), str(d)])
    assert r.exit_code == 3 and "the drive's own GNSS is 111,0" in _text(r) and "from its reference.csv" in _text(r)


def test_a_track_of_another_day_eval_exits_3(comma_drive_path, comma_track, tmp_path):
    write_track_csv(_moved(comma_track, dt_s=-86400.0), tmp_path / "other.csv")
    r = runner.invoke(app, ["eval", str(tmp_path / "other.csv"), str(comma_drive_path)])
    assert r.exit_code == 3, r.output
    assert ("the track's positions [2018-08-01 16:14:48.5" in _text(r) and "do not overlap in time (86,3" in _text(r)
            and "the track is from another drive" in _text(r))


def test_eval_findings_bound(comma_drive, comma_track):
    assert eval_findings(comma_track, comma_drive) == ()
    # 0.005 deg north (556 m): a bad track, but one of this road; 0.02 deg (2.2 km): not of this drive
    assert eval_findings(_moved(comma_track, north_deg=0.005), comma_drive) == ()
    (far,) = eval_findings(_moved(comma_track, north_deg=0.02), comma_drive)
    assert far.kind == CheckKind.TRACK_OTHER_DRIVE and far.is_error and f"more than {MAX_MEDIAN_ERROR_M:,.0f} m" in far.message
    (far,) = eval_findings(_moved(comma_track, east_deg=120.0), comma_drive)  # another continent
    assert "median horizontal error" in far.message


def test_eval_of_the_bundled_drive_as_before_and_strict(comma_drive_path, tmp_path):
    track = tmp_path / "t.csv"
    assert runner.invoke(app, ["run", str(comma_drive_path), "-o", str(track)]).exit_code == 0
    r = runner.invoke(app, ["eval", str(track), str(comma_drive_path), "--strict"])
    assert r.exit_code == 0, r.output
    assert "warning" not in r.output and "lateral mean" in r.output
    # a faulted run scored against the unfaulted GNSS is a warning; --strict makes it exit 3 after the table
    faulted = tmp_path / "f.csv"
    assert runner.invoke(app, ["run", str(comma_drive_path), "-o", str(faulted), "--fault", "gnss-off@15:45"]).exit_code == 0
    r = runner.invoke(app, ["eval", str(faulted), str(comma_drive_path), "--unfaulted-baseline"])
    assert r.exit_code == 0 and "unfaulted" in r.output
    r = runner.invoke(app, ["eval", str(faulted), str(comma_drive_path), "--unfaulted-baseline", "--strict"])
    assert r.exit_code == 3 and "lateral mean" in r.output and "error: --strict: 1 warning(s)" in _text(r)
